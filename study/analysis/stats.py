"""Aggregate scores with rliable: IQM and stratified-bootstrap confidence intervals.

``scores`` arrays are ``(runs, tasks)``: one row per seed, one column per task, each entry a
run's final score normalised by its suite's constant (:data:`SCORE_SCALE`).

rliable's bootstrap draws from numpy's *global* RNG even when given ``random_state``; every call
here seeds it for the duration of the call and restores it afterwards, so the same scores give
the same intervals, byte for byte, and the caller's global RNG is untouched.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Mapping

import numpy as np
from rliable import library as rly
from rliable import metrics

SCORE_SCALE = {"dmc": 1000.0}
"""Per-suite normalisation constant: a DMC episode's return is at most 1000."""
DEFAULT_REPS = 2000
"""Bootstrap repetitions by default (rliable's own default, 50,000, is slower and changes little)."""


@contextlib.contextmanager
def seeded_global_numpy(seed: int) -> Iterator[None]:
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all entries of ``scores`` (any shape)."""
    return float(metrics.aggregate_iqm(np.asarray(scores, dtype=float)))


def iqm_intervals(score_dict: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS, seed: int = 0,
                  confidence: float = 0.95) -> dict[str, tuple[float, float, float]]:
    """``{name: (iqm, low, high)}`` for ``score_dict[name]: (runs, tasks)``, stratified over tasks."""
    out: dict[str, tuple[float, float, float]] = {}
    for name in sorted(score_dict):  # one seeded draw per entry: adding a cell never moves another's CI
        scores = np.asarray(score_dict[name], dtype=float)
        if scores.ndim != 2 or scores.shape[0] == 0:
            raise ValueError(f"scores for {name!r} must be (runs, tasks) with runs >= 1; got {scores.shape}")
        if scores.shape[0] == 1:
            value = iqm(scores)
            out[name] = (value, value, value)
            continue
        with seeded_global_numpy(seed), warnings.catch_warnings():
            # arch deprecates rliable's RandomState hand-off; the global seed above is what counts.
            warnings.simplefilter("ignore", FutureWarning)
            points, intervals = rly.get_interval_estimates(
                {name: scores}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps,
                confidence_interval_size=confidence, random_state=np.random.RandomState(seed))
        out[name] = (float(points[name][0]), float(intervals[name][0, 0]), float(intervals[name][1, 0]))
    return out
