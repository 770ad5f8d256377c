"""Random PadResize (the paper's Rand PR) and Rotate (Ro)."""

from __future__ import annotations

import dataclasses
import math

import torch

from agent.augment.base import Augmentation, Params, register
from agent.augment.checks import check_bool
from agent.augment.resample import pad_resize, sample_grid
from agent.augment.strength import StrengthSpec, draw_strength, parse_strength, split_pads


@register("rand_pr")
@dataclasses.dataclass
class RandPadResize(Augmentation):
    """Random PadResize (PR): zero-pad ``strength`` pixels split over top/bottom/left/right, resize back to H x W.

    No source pixel is lost (unlike PadCrop). Done as one bilinear resampling per batch.

    Default draws, following the paper and the authors' released code: the strength once per batch
    (the paper: "the specific strength applied to different batches is randomly sampled"), the
    horizontal/vertical share of it once per batch, and each axis' share between its two sides per
    sample, so every sample gets its own content location while the batch shares one scaling.
    ``strength_per_sample`` and ``split_per_sample`` draw those per sample instead (more diversity
    inside a batch, and a slower per-sample-scale resampling).
    """

    title = "Rand PR"
    abbreviation = "PR"
    in_paper_tables = True
    strength_param = "strength"
    strength_unit = "pixels"

    strength: StrengthSpec = dataclasses.field(default_factory=lambda: [0, 16])
    """Total pixels padded (top+bottom+left+right), fixed or a range [lo, hi]; the paper uses [0, 16]."""
    strength_per_sample: bool = False
    """Draw the strength per sample instead of once per batch."""
    split_per_sample: bool = False
    """Draw the horizontal/vertical share of the strength per sample instead of once per batch (implied by ``strength_per_sample``)."""

    def __post_init__(self):
        self._strength = parse_strength(self.strength, "strength", integer=True)
        check_bool(self.strength_per_sample, "strength_per_sample")
        check_bool(self.split_per_sample, "split_per_sample")

    def sample(self, shape, *, generator, device) -> Params:
        n = shape[0]
        total = draw_strength(self._strength, n, per_sample=self.strength_per_sample, integer=True,
                              generator=generator, device=device)
        share_axes = not (self.split_per_sample or self.strength_per_sample)
        pads = split_pads(total, generator, share_axes=share_axes)
        return {"pads": pads}  # (N, 4): top, bottom, left, right

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        return pad_resize(x, params["pads"])


@register("rotate")
@dataclasses.dataclass
class Rotate(Augmentation):
    """Rotate (Ro) about the image centre by +-``degrees`` (sign uniform per sample), bilinear, zero fill."""

    title = "Rotate"
    abbreviation = "Ro"
    in_paper_tables = True
    strength_param = "degrees"
    strength_unit = "degrees"

    degrees: StrengthSpec = 5.0
    """Rotation angle magnitude in degrees (the strength), fixed or a range [lo, hi] with 0 <= lo <= hi <= 180."""
    strength_per_sample: bool = False
    """Draw the angle magnitude per sample instead of once per batch."""

    def __post_init__(self):
        self._degrees = parse_strength(self.degrees, "degrees", integer=False, maximum=180)
        check_bool(self.strength_per_sample, "strength_per_sample")

    def sample(self, shape, *, generator, device) -> Params:
        n = shape[0]
        magnitude = draw_strength(self._degrees, n, per_sample=self.strength_per_sample, integer=False,
                                  generator=generator, device=device)
        sign = torch.randint(0, 2, (n,), generator=generator, device=device) * 2 - 1
        return {"degrees": magnitude * sign}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        angle = params["degrees"] * (math.pi / 180)
        if not bool(angle.any()):
            return x
        h, w = x.shape[-2:]
        # inverse map: output pixel (u, v) relative to the centre reads the source turned back by the
        # angle; a positive angle turns the content counter-clockwise on screen (rows grow downwards)
        v = (torch.arange(h, device=x.device, dtype=torch.float32) - (h - 1) / 2)[None, :, None]
        u = (torch.arange(w, device=x.device, dtype=torch.float32) - (w - 1) / 2)[None, None, :]
        cos, sin = angle.cos()[:, None, None], angle.sin()[:, None, None]

        def coords(a: int, b: int):
            return (cos[a:b] * u - sin[a:b] * v + (w - 1) / 2, sin[a:b] * u + cos[a:b] * v + (h - 1) / 2)

        return sample_grid(x, coords)
