"""Arithmetic on images of any dtype: the dtype it runs in, and results made ready for the input's dtype."""

from __future__ import annotations

import torch


def work_dtype(x: torch.Tensor) -> torch.dtype:
    """The dtype arithmetic on ``x`` runs in: its own if floating, float32 for integer images."""
    return x.dtype if x.is_floating_point() else torch.float32


def as_float(x: torch.Tensor) -> torch.Tensor:
    """The working copy for arithmetic: float inputs as they are, integer images as float32."""
    return x if x.is_floating_point() else x.float()


def round_for(y: torch.Tensor, x: torch.Tensor, *, clamp: bool = True) -> torch.Tensor:
    """An arithmetic result made ready for ``x``'s dtype, still in its own: integer images rounded (and clamped).

    ``clamp=False`` skips the clamp when ``y`` is a convex blend of ``x``'s pixels and zero (it cannot
    leave the range). Converting the result (a copy into an output of ``x``'s dtype) is then exact.
    """
    if x.is_floating_point():
        return y
    y = y.round_()
    if clamp:
        info = torch.iinfo(x.dtype)
        y = y.clamp_(info.min, info.max)
    return y
