"""Cutout and colour jitter: the erasing and photometric operations of the type-diversity study.

The paper abbreviates its sixth operation "Co" without spelling it out. ``co`` means **cutout**
here: the paper names its operations by their first letters (PadCrop -> PC, PadResize -> PR,
CropShift -> CS, Translate -> Tr, Rotate -> Ro), which makes Cutout "Co" and would make Color
Jitter "CJ"; cutout also has a strength in pixels like the other five. ``color_jitter`` is
provided so a grid can run the other reading.
"""

from __future__ import annotations

import dataclasses
import math

import torch

from agent.augment.base import Augmentation, Params, register
from agent.augment.checks import check_bool, check_number
from agent.augment.dtypes import as_float, round_for, work_dtype
from agent.augment.outputs import computed_into_new_batch
from agent.augment.resample import blockwise
from agent.augment.strength import StrengthSpec, draw_strength, parse_strength, uniform_upto
from agent.errors import ConfigError


@register("cutout")
@dataclasses.dataclass
class Cutout(Augmentation):
    """Cutout (Co): fill one square of side ``size`` with zeros, placed uniformly inside the frame, in every channel."""

    title = "Cutout"
    abbreviation = "Co"
    in_paper_tables = True
    strength_param = "size"
    strength_unit = "pixels"

    moves_pixels_only = True

    size: StrengthSpec = 16
    """Side of the erased square in pixels (the strength), fixed or a range [lo, hi]."""
    strength_per_sample: bool = False
    """Draw the side per sample instead of once per batch."""

    def __post_init__(self):
        self._size = parse_strength(self.size, "size", integer=True)
        check_bool(self.strength_per_sample, "strength_per_sample")

    def sample(self, shape, *, generator, device) -> Params:
        n, _, h, w = shape
        side = draw_strength(self._size, n, per_sample=self.strength_per_sample, integer=True,
                             generator=generator, device=device).clamp(max=min(h, w))
        top = uniform_upto(h - side, generator)
        left = uniform_upto(w - side, generator)
        return {"side": side, "top": top, "left": left}

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        side, top, left = params["side"][:, None], params["top"][:, None], params["left"][:, None]
        if not bool(side.any()):
            return x
        h, w = x.shape[-2:]
        i = torch.arange(h, device=x.device)[None]
        j = torch.arange(w, device=x.device)[None]
        inside = ((i >= top) & (i < top + side))[:, :, None] & ((j >= left) & (j < left + side))[:, None, :]
        return computed_into_new_batch(torch.mul, x, (~inside)[:, None].to(x.dtype), like=x)


# ITU-R 601 luma weights (torchvision's grayscale), and the YIQ basis used for the hue rotation.
_LUMA = torch.tensor([0.299, 0.587, 0.114])
_RGB_TO_YIQ = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])


@register("color_jitter")
@dataclasses.dataclass
class ColorJitter(Augmentation):
    """Colour jitter: random brightness, contrast, saturation and hue per sample, the same for every frame of the stack.

    With strength s, brightness, contrast and saturation factors are uniform in [1 - s*w, 1 + s*w]
    (w the per-property weight below) and the hue turns by a uniform angle in [-s*w_hue, s*w_hue]
    of a full turn. All four are linear in RGB, so they are fused into one 3x3 matrix and offset
    per sample (applied as brightness, then contrast, saturation, hue) with one clamp at the end,
    unlike torchvision's random order with a clamp after each step. Channels are RGB triplets
    (a stack of frames), so the channel count must be a multiple of 3.
    """

    title = "Color Jitter"
    abbreviation = "CJ"
    strength_param = "strength"
    strength_unit = "fraction"

    strength: StrengthSpec = 0.2
    """Jitter strength s (fraction), fixed or a range [lo, hi] with 0 <= lo <= hi <= 1."""
    brightness: float = 1.0
    """Weight of brightness in the strength (0 turns it off)."""
    contrast: float = 1.0
    """Weight of contrast in the strength (0 turns it off)."""
    saturation: float = 1.0
    """Weight of saturation in the strength (0 turns it off)."""
    hue: float = 0.5
    """Weight of hue in the strength: the hue turns by at most s*hue of a full turn (0 turns it off)."""
    max_value: float = 255.0
    """Pixel value of full intensity (255 for observations as stored; 1 for images scaled to [0, 1]); output is clamped to [0, max_value]."""
    strength_per_sample: bool = False
    """Draw the strength per sample instead of once per batch."""

    def __post_init__(self):
        self._strength = parse_strength(self.strength, "strength", integer=False, maximum=1)
        check_number(self.max_value, "max_value", above=0)
        for name in ("brightness", "contrast", "saturation", "hue"):
            check_number(getattr(self, name), name, minimum=0, maximum=1)
        check_bool(self.strength_per_sample, "strength_per_sample")

    def sample(self, shape, *, generator, device) -> Params:
        n = shape[0]
        if shape[1] % 3:
            raise ConfigError(f"color_jitter needs RGB frames: channels must be a multiple of 3; got {shape[1]}")
        s = draw_strength(self._strength, n, per_sample=self.strength_per_sample, integer=False,
                          generator=generator, device=device)
        u = torch.rand(n, 4, generator=generator, device=device) * 2 - 1  # uniform in [-1, 1]
        weights = torch.tensor([self.brightness, self.contrast, self.saturation, self.hue], device=device)
        amount = u * weights * s[:, None]
        return {"factors": 1 + amount[:, :3], "hue": amount[:, 3]}  # factors: brightness, contrast, saturation

    def apply(self, x: torch.Tensor, params: Params) -> torch.Tensor:
        factors, hue = params["factors"], params["hue"]
        if not bool((factors != 1).any() or hue.any()):
            return x
        n, c, h, w = x.shape
        frames = c // 3
        dtype = work_dtype(x)
        matrix, tail = self._linear_map(factors.to(dtype), hue.to(dtype))
        luma = _LUMA.to(x.device, dtype)
        # contrast blends each frame with its mean luma after brightness: an offset tail @ 1 * (1 - c) * b * mean
        weight = ((1 - factors[:, 1]) * factors[:, 0]).to(dtype)

        def block(a: int, b: int) -> torch.Tensor:
            xf = as_float(x[a:b]).reshape((b - a) * frames, 3, h * w)
            mean_luma = (luma @ xf.mean(dim=2).T).reshape(b - a, frames)  # (block, frames)
            offset = (tail.sum(dim=2)[a:b, None, :] * (weight[a:b, None] * mean_luma)[:, :, None])
            out = torch.baddbmm(offset.reshape(-1, 3, 1), matrix[a:b].repeat_interleave(frames, dim=0), xf)
            return round_for(out.clamp_(0, self.max_value).view(b - a, c, h, w), x, clamp=False)  # clamped already

        return blockwise(x, block)

    @staticmethod
    def _linear_map(factors: torch.Tensor, hue: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The per-sample ``(n, 3, 3)`` matrix of the fused jitter and the part after contrast (for the offset)."""
        device, dtype = factors.device, factors.dtype
        brightness, contrast, saturation = factors.unbind(1)
        eye = torch.eye(3, device=device, dtype=dtype)
        gray = _LUMA.to(device, dtype)[None, :].expand(3, 3)  # every output channel gets the luma
        sat = saturation[:, None, None] * eye + (1 - saturation)[:, None, None] * gray
        theta = hue * 2 * math.pi
        rot = torch.zeros(len(hue), 3, 3, device=device, dtype=dtype)
        rot[:, 0, 0] = 1
        rot[:, 1, 1], rot[:, 1, 2] = theta.cos(), -theta.sin()
        rot[:, 2, 1], rot[:, 2, 2] = theta.sin(), theta.cos()
        yiq = _RGB_TO_YIQ.to(device, dtype)
        tail = torch.linalg.inv(yiq) @ rot @ yiq @ sat  # hue after saturation, both after brightness and contrast
        return tail * (brightness * contrast)[:, None, None], tail
