"""Aggregate scores with rliable: IQM and stratified-bootstrap confidence intervals.

``scores`` arrays are ``(runs, tasks)``: one row per seed, one column per task, each entry a
run's final score normalised by its suite's constant (:data:`SCORE_SCALE`). A task with fewer runs
than the others has NaN below its last run: NaN means "no run", and the stratified bootstrap
resamples each task's own runs (so no seed is dropped to make a rectangle). rliable needs equal runs
per task; :func:`interval_estimates` with ``method="rliable"`` uses the vectorised estimator
(:mod:`study.read.bootstrap`, the one the reports use) for a NaN-padded matrix.

rliable's bootstrap draws from numpy's *global* RNG even when given ``random_state``; every call
here seeds it for the duration of the call and restores it afterwards, so the same scores give
the same intervals, byte for byte, and the caller's global RNG is untouched.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Mapping

import numpy as np

from study.read import DEFAULT_REPS, bootstrap

SCORE_SCALE = {"dmc": 1000.0}
"""Per-suite normalisation constant: a DMC episode's return is at most 1000."""


@contextlib.contextmanager
def seeded_global_numpy(seed: int) -> Iterator[None]:
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all entries of ``scores`` (any shape; NaN entries are absent runs)."""
    from rliable import metrics

    scores = np.asarray(scores, dtype=float)
    return float(metrics.aggregate_iqm(scores[~np.isnan(scores)]))


def is_ragged(scores: np.ndarray) -> bool:
    """Whether a ``(runs, tasks)`` matrix is NaN-padded (tasks with unequal numbers of runs)."""
    return bool(np.isnan(np.asarray(scores, dtype=float)).any())


def iqm_intervals(score_dict: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS, seed: int = 0,
                  confidence: float = 0.95) -> dict[str, tuple[float, float, float]]:
    """``{name: (iqm, low, high)}`` for ``score_dict[name]: (runs, tasks)``, stratified over tasks."""
    # imported where used: rliable's library imports arch, a second of every report's start
    from rliable import library as rly
    from rliable import metrics

    out: dict[str, tuple[float, float, float]] = {}
    for name in sorted(score_dict):  # one seeded draw per entry: adding a cell never moves another's CI
        scores = np.asarray(score_dict[name], dtype=float)
        if scores.ndim != 2 or scores.shape[0] == 0:
            raise ValueError(f"scores for {name!r} must be (runs, tasks) with runs >= 1; got {scores.shape}")
        if is_ragged(scores):  # rliable cannot take unequal runs per task: the same estimator, vectorised
            out[name] = bootstrap_iqm(scores, reps=reps, seed=seed, confidence=confidence)
            continue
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


# -- the vectorised estimator (study.read.bootstrap) behind the reports --------------------------------------

def bootstrap_iqm(scores: np.ndarray, reps: int = DEFAULT_REPS, seed: int = 0,
                  confidence: float = 0.95) -> tuple[float, float, float]:
    """``(iqm, low, high)`` of ``scores: (runs, tasks)`` with a stratified (per-task) bootstrap; a NaN-padded
    matrix resamples each task's own runs."""
    return bootstrap.iqm_intervals({"": scores}, reps=reps, seed=seed, confidence=confidence)[""]


def interval_estimates(score_dict: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS, seed: int = 0,
                       method: str = "vectorised") -> dict[str, tuple[float, float, float]]:
    """``{name: (iqm, low, high)}`` by ``method``: ``vectorised`` (default, fast: every entry at once) or
    ``rliable``."""
    if method == "rliable":
        return iqm_intervals(score_dict, reps=reps, seed=seed)
    if method != "vectorised":
        raise ValueError(f"unknown bootstrap method {method!r}; valid: vectorised, rliable")
    return bootstrap.iqm_intervals(score_dict, reps=reps, seed=seed)


def performance_profile(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Fraction of (runs x tasks) scores above each threshold in ``taus`` (rliable's run-score profile)."""
    return bootstrap.performance_profiles({"": scores}, taus)[""]


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = DEFAULT_REPS, seed: int = 0,
                               method: str = "vectorised") -> tuple[float, float, float]:
    """P(X > Y) averaged over tasks (ties count 1/2) for ``x: (n, tasks)``, ``y: (m, tasks)``, with a 95%
    stratified-bootstrap interval: ``vectorised`` (:func:`bootstrap.improvement_intervals`) or ``rliable``
    (equal runs per task only)."""
    if method == "vectorised":
        return bootstrap.improvement_intervals({"xy": (x, y)}, reps=reps, seed=seed)["xy"]
    if method != "rliable":
        raise ValueError(f"unknown bootstrap method {method!r}; valid: vectorised, rliable")
    from rliable import library as rly
    from rliable import metrics

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    with seeded_global_numpy(seed), warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        points, intervals = rly.get_interval_estimates(
            {"xy": (x, y)}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=reps,
            random_state=np.random.RandomState(seed))
    return float(points["xy"][0]), float(intervals["xy"][0, 0]), float(intervals["xy"][1, 0])
