"""Spatial diversity D on a log2 axis, unlimited (inf) one octave past the largest finite D."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd


def d_ticks(ax, values) -> None:
    """Spatial diversity on a log2 axis; unlimited (inf) is drawn one octave past the largest finite D."""
    finite = sorted({float(v) for v in values if math.isfinite(v)})  # each D once: repeated ticks run together
    top = (finite[-1] * 2) if finite else 1
    ticks = finite + ([top] if any(math.isinf(v) for v in values) else [])
    ax.set_xscale("log", base=2)
    ax.set_xticks(ticks)
    ax.set_xticklabels([f"{t:g}" for t in finite] + (["∞"] if len(ticks) > len(finite) else []))


def d_positions(values: pd.Series) -> np.ndarray:
    finite = values[np.isfinite(values)]
    top = (finite.max() * 2) if len(finite) else 1
    return np.where(np.isfinite(values), values, top)
