"""Single operations: ``none`` and DrQ-v2's random shift ``pad_crop`` (the paper's PC)."""

from __future__ import annotations

import dataclasses

import torch

from agent.augment.base import Augmentation, Params, register
from agent.augment.checks import check_bool
from agent.augment.resample import gather_shifted
from agent.augment.strength import StrengthSpec, draw_strength, parse_strength, uniform_upto


@register("none")
@dataclasses.dataclass
class NoAugmentation(Augmentation):
    """The identity: the agent trains on raw observations."""

    title = "w/o DA"

    moves_pixels_only = True

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        return x


@register("pad_crop")
@dataclasses.dataclass
class PadCrop(Augmentation):
    """DrQ-v2's random shift (PC): replicate-pad by ``pad``, then crop back at an integer offset in [0, 2*pad].

    DrQ-v2 writes this as a bilinear ``grid_sample`` at integer shifts, which reads source pixels
    exactly; replicate padding is index clamping, so one integer gather of clamped indices gives the
    identical output with no padding copy and no interpolation.
    """

    title = "PadCrop"
    abbreviation = "PC"
    in_paper_tables = True
    strength_param = "pad"
    strength_unit = "pixels"

    moves_pixels_only = True

    pad: StrengthSpec = 4
    """Pixels of replicate padding on each side (the strength), fixed or a range [lo, hi]; the shift per axis is uniform in [0, 2*pad]."""
    strength_per_sample: bool = False
    """Draw ``pad`` from its range per sample instead of once per batch."""

    def __post_init__(self):
        self._pad = parse_strength(self.pad, "pad", integer=True)
        check_bool(self.strength_per_sample, "strength_per_sample")

    def sample(self, shape, *, generator, device) -> Params:
        n = shape[0]
        pad = draw_strength(self._pad, n, per_sample=self.strength_per_sample, integer=True,
                            generator=generator, device=device)
        shift = uniform_upto((2 * pad)[:, None].expand(n, 2).contiguous(), generator)
        return {"pad": pad, "shift": shift}  # shift (N, 2): (dx, dy) in pixels of the padded image

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        pad, shift = params["pad"], params["shift"]
        if not bool(pad.any()):
            return x
        h, w = x.shape[-2:]
        offset = (shift - pad[:, None])  # (dx, dy) relative to the unpadded image
        rows = (offset[:, 1:2] + torch.arange(h, device=x.device)).clamp_(0, h - 1)
        cols = (offset[:, 0:1] + torch.arange(w, device=x.device)).clamp_(0, w - 1)
        return gather_shifted(x, rows, cols)
