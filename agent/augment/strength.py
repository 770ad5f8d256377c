"""Strengths and the pixel counts they become: parsed from a spec, drawn per batch, pads split among sides.

Strength follows the paper's "Customized DA with Controllable Hardness and Diversity": an op has a
fixed strength ``s`` or a range ``[lo, hi]`` (strength diversity). The strength applied is drawn
uniformly from the range once per batch (the paper: "the specific strength applied to different
batches is randomly sampled from the given range"); ``strength_per_sample: true`` draws one per
sample instead. Pixel strengths are integers drawn uniformly from ``{lo, ..., hi}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Real

import torch

from agent.config import BOUNDS
from agent.errors import ConfigError

StrengthSpec = int | float | Sequence[int | float]


MAX_PIXELS = int(BOUNDS["env.image_size"][1])
"""Largest pixel strength (pad, shift, cutout size): the largest image an environment renders; a larger one
leaves nothing of the frame."""


def parse_strength(value: StrengthSpec, name: str, *, integer: bool, minimum: float = 0,
                   maximum: float | None = None) -> tuple[float, float]:
    """A fixed strength ``s`` or a range ``[lo, hi]`` as ``(lo, hi)``; checked against the bounds (pixel
    strengths, ``integer``, at most :data:`MAX_PIXELS` unless ``maximum`` says otherwise)."""
    if integer and maximum is None:
        maximum = MAX_PIXELS
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise ConfigError(f"{name} must be a number or a range [lo, hi]; got {value!r}")
        lo, hi = value
    else:
        lo = hi = value
    for v in (lo, hi):
        ok = isinstance(v, int) if integer else isinstance(v, Real)
        if isinstance(v, bool) or not ok:
            kind = "integers (pixels)" if integer else "numbers"
            raise ConfigError(f"{name} must be {kind}, fixed or a range [lo, hi]; got {value!r}")
    upper = "" if maximum is None else f" and <= {maximum}"
    if lo > hi or lo < minimum or (maximum is not None and hi > maximum):
        raise ConfigError(f"{name} must satisfy {minimum} <= lo <= hi{upper}; got {value!r}")
    return lo, hi


def draw_strength(bounds: tuple[float, float], n: int, *, per_sample: bool, integer: bool,
                  generator: torch.Generator, device) -> torch.Tensor:
    """Strengths for ``n`` samples, uniform on the range: one value shared by the batch unless ``per_sample``.

    Returns int64 for pixel strengths, float32 otherwise, shape ``(n,)``.
    """
    lo, hi = bounds
    count = n if per_sample else 1
    if integer:
        s = torch.randint(int(lo), int(hi) + 1, (count,), generator=generator, device=device)
    else:
        s = lo + (hi - lo) * torch.rand(count, generator=generator, device=device)
    return s.expand(n).clone() if count == 1 else s


def uniform_upto(high: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """An integer uniform on ``{0, ..., high}`` for each element of the int64 tensor ``high``."""
    u = torch.rand(high.shape, generator=generator, device=high.device)
    return torch.minimum((u * (high + 1).to(u.dtype)).long(), high)


def split_pads(total: torch.Tensor, generator: torch.Generator, *, share_axes: bool = False) -> torch.Tensor:
    """Split each total into ``(top, bottom, left, right)`` pixel counts summing to it; ``(n, 4)`` int64.

    The split follows the authors' released Rand PR: the horizontal share is uniform on
    ``{0..total}``, the rest goes vertical, and each axis' share is split uniformly between its two
    sides per sample. ``share_axes`` draws one horizontal share for the whole batch (all totals equal).
    """
    horizontal = uniform_upto(total[:1] if share_axes else total, generator).expand_as(total)
    vertical = total - horizontal
    top = uniform_upto(vertical, generator)
    left = uniform_upto(horizontal, generator)
    return torch.stack([top, vertical - top, left, horizontal - left], dim=1)
