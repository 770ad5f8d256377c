"""Single operations: ``none`` and DrQ-v2's random shift ``pad_crop``."""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F

from agent.augment.base import Augmentation, Params, register
from agent.errors import ConfigError


@register("none")
@dataclasses.dataclass
class NoAugmentation(Augmentation):
    """The identity: the agent trains on raw observations."""

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        return x


@register("pad_crop")
@dataclasses.dataclass
class PadCrop(Augmentation):
    """DrQ-v2's random shift: replicate-pad by ``pad``, then crop back at an integer offset in [0, 2*pad].

    DrQ-v2 writes this as a bilinear ``grid_sample`` at integer shifts, which reads source pixels
    exactly, so an integer crop gives the identical output with no interpolation work.
    """

    pad: int = 4
    """Pixels of replicate padding on each side; the shift per axis is uniform in [0, 2*pad]."""

    def __post_init__(self):
        if not isinstance(self.pad, int) or isinstance(self.pad, bool) or self.pad < 0:
            raise ConfigError(f"pad must be an integer >= 0; got {self.pad!r}")

    def sample(self, shape, *, generator, device) -> Params:
        n = shape[0]
        shift = torch.randint(0, 2 * self.pad + 1, (n, 2), generator=generator, device=device)
        return {"shift": shift}  # (N, 2): (dx, dy) in pixels of the padded image

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        if self.pad == 0:
            return x
        n, c, h, w = x.shape
        p = self.pad
        padded = F.pad(x if x.is_floating_point() else x.float(), (p, p, p, p), mode="replicate")
        shift = params["shift"]
        rows = (shift[:, 1:2] + torch.arange(h, device=x.device))  # (N, H)
        cols = (shift[:, 0:1] + torch.arange(w, device=x.device))  # (N, W)
        batch = torch.arange(n, device=x.device)[:, None, None]
        out = padded.permute(0, 2, 3, 1)[batch, rows[:, :, None], cols[:, None, :]]  # (N, H, W, C)
        return out.permute(0, 3, 1, 2).to(x.dtype).contiguous()
