"""One vectorised stratified bootstrap for every interval the reports draw, for all cells of a study at once.

rliable (``rliable.library.get_interval_estimates``) resamples with arch one repetition at a time, one cell and
one metric function per call (about 1 ms a repetition): at paper scale (31 cells x 2000 repetitions x five
metrics) that is minutes. Here the same estimator runs on arrays:

- ``data``: ``(cells, runs, tasks)``, NaN-padded: a cell's task with fewer runs than the longest has NaN below its
  last run (NaN means "no run"), so cells of unequal size share one array;
- bootstrap samples: ``(cells, reps, runs, tasks)``, each cell's and task's runs resampled with replacement among
  themselves (stratified by task, as rliable's ``StratifiedBootstrap``); padding stays padding;
- statistics: ``(cells, reps)`` per metric, then the percentile interval (arch's default, which rliable uses).

Point estimates are rliable's definitions on the observed matrix: median and mean of the per-task mean scores,
IQM (``scipy.stats.trim_mean(x, 0.25)`` over every run and task), optimality gap (``gamma`` minus the mean of the
scores clipped at ``gamma``), probability of improvement (per task the Mann-Whitney U over ``n m`` pairs, averaged
over tasks); with NaN padding the same definitions over the runs there are. The tests
(tests/study/read/test_bootstrap.py) hold them to rliable (exact to float rounding) and the intervals to
``get_interval_estimates`` within bootstrap noise.

Memory is bounded: repetitions are drawn in blocks of :data:`BLOCK` and cells are grouped so that one group's
samples hold at most :data:`MAX_ELEMENTS` numbers (32 MiB of float64), whatever the study's size.

Randomness: rliable draws from numpy's global RNG even when given ``random_state``; here every cell has its own
``numpy.random.Generator`` per block, seeded by ``(seed, crc32(cell name), block)``. So the same scores and seed
give the same intervals byte for byte, adding a cell moves no other cell's interval, two cells of the same shape
are resampled independently (as rliable resamples ``x`` and ``y`` of a probability of improvement), and
neither the grouping of cells nor the caller's global RNG changes anything.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

BLOCK = 500
"""Repetitions drawn by one generator: the unit of chunking over repetitions (results do not depend on grouping)."""
MAX_ELEMENTS = 1 << 22
"""At most this many resampled scores in memory at once (32 MiB of float64), per group of cells and block."""
METRICS = ("Median", "IQM", "Mean", "Optimality gap")
"""rliable's four aggregate metrics, in the order :func:`aggregate_intervals` returns them."""


@dataclass(frozen=True)
class Cells:
    """Score matrices of named cells as one NaN-padded array.

    ``data``: ``(cells, runs + 1, tasks)``, the last row all NaN (where padded draws point); ``counts``:
    ``(cells, tasks)`` runs per cell and task (0: the cell has no run of that task, the task is absent).
    """

    names: tuple[str, ...]
    data: np.ndarray
    counts: np.ndarray

    @property
    def runs(self) -> int:
        return self.data.shape[1] - 1

    @property
    def tasks(self) -> int:
        return self.data.shape[2]


def stack(score_dict: Mapping[str, np.ndarray]) -> Cells:
    """The cells of ``score_dict`` (``{name: (runs, tasks)}``, NaN-padded; same tasks) in sorted name order, each
    task's runs moved to the top of its column (a NaN is no run wherever it is)."""
    names = tuple(sorted(score_dict))
    matrices = [np.asarray(score_dict[n], dtype=float) for n in names]
    for name, m in zip(names, matrices, strict=True):
        if m.ndim != 2 or m.shape[0] == 0:
            raise ValueError(f"scores for {name!r} must be (runs, tasks) with runs >= 1; got {m.shape}")
    if len({m.shape[1] for m in matrices}) > 1:
        raise ValueError("every cell must have the same tasks; got " + ", ".join(f"{n}: {m.shape[1]}"
                                                                              for n, m in zip(names, matrices,
                                                                                              strict=True)))
    runs = max((m.shape[0] for m in matrices), default=0)
    tasks = matrices[0].shape[1] if matrices else 0
    data = np.full((len(names), runs + 1, tasks), np.nan)
    counts = np.zeros((len(names), tasks), dtype=np.int64)
    for c, m in enumerate(matrices):
        for t in range(tasks):
            column = m[:, t][~np.isnan(m[:, t])]
            data[c, :len(column), t] = column
            counts[c, t] = len(column)
    return Cells(names, data, counts)


# -- the metrics of (..., runs, tasks) arrays whose NaN entries are absent runs -------------------------------

def _task_means(x: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """``(..., tasks)`` mean score per task; NaN where a task has no run. ``counts`` broadcasts to it."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, np.nansum(x, axis=-2) / counts, np.nan)


def median_of_means(x: np.ndarray, counts: np.ndarray) -> np.ndarray:
    return np.nanmedian(_task_means(x, counts), axis=-1)


def mean_of_means(x: np.ndarray, counts: np.ndarray) -> np.ndarray:
    return np.nanmean(_task_means(x, counts), axis=-1)


def optimality_gap(x: np.ndarray, counts: np.ndarray, gamma: float = 1.0) -> np.ndarray:
    total = counts.sum(axis=-1)
    return gamma - np.nansum(np.minimum(x, gamma), axis=(-2, -1)) / total


def iqm(x: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Interquartile mean over every run and task, exactly ``scipy.stats.trim_mean(values, 0.25)``."""
    flat = np.sort(x.reshape(*x.shape[:-2], -1), axis=-1)  # NaN (no run) sorts last
    total = np.asarray(counts.sum(axis=-1))[..., None]
    cut = (total * 0.25).astype(np.int64)  # scipy: int(proportiontocut * nobs)
    k = np.arange(flat.shape[-1])
    keep = (k >= cut) & (k < total - cut)
    return np.where(keep, flat, 0.0).sum(axis=-1) / (total - 2 * cut)[..., 0]


AGGREGATES = (median_of_means, iqm, mean_of_means, optimality_gap)
"""The functions of :data:`METRICS`, each ``(x: (..., runs, tasks), counts: (..., tasks)) -> (...)``."""


def _exact(function, m: np.ndarray) -> float:
    """``function``'s point estimate on one cell's ``(runs, tasks)`` matrix with rliable's own numpy/scipy
    operations where the matrix is rectangular (so the value is rliable's to the last bit), the same
    definition over each task's runs where it is NaN-padded."""
    from scipy import stats

    present = ~np.isnan(m)
    if present.all():
        means = np.mean(m, axis=0)
        values = m
    else:
        columns = [m[:, t][present[:, t]] for t in range(m.shape[1]) if present[:, t].any()]
        means = np.array([np.mean(c) for c in columns])
        values = np.concatenate(columns)
    if function is median_of_means:
        return float(np.median(means))
    if function is mean_of_means:
        return float(np.mean(means))
    if function is iqm:
        return float(stats.trim_mean(values, proportiontocut=0.25, axis=None))
    if function is optimality_gap:
        return float(1.0 - np.mean(np.minimum(values, 1.0)))
    counts = present.sum(axis=0)
    return float(function(np.where(present, m, np.nan), counts))


def _percentile_interval(stats: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    alpha = (1 - confidence) / 2
    low, high = np.percentile(stats, [100 * alpha, 100 * (1 - alpha)], axis=-1)
    return low, high


# -- resampling ------------------------------------------------------------------------------------------------

def _generator(seed: int, name: str, block: int) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode()), block])


def _draw_indices(cells: Cells, which: Sequence[int], reps: int, seed: int, block: int) -> np.ndarray:
    """``(len(which), reps, runs, tasks)`` row indices into ``cells.data``: per cell and task, ``counts`` draws
    among its runs, the rest pointing at the NaN row."""
    idx = np.full((len(which), reps, cells.runs, cells.tasks), cells.runs, dtype=np.int64)
    for g, c in enumerate(which):
        rng = _generator(seed, cells.names[c], block)
        for t, n in enumerate(cells.counts[c]):
            if n:
                idx[g, :, :n, t] = rng.integers(0, n, size=(reps, n))
    return idx


def _blocks(reps: int) -> list[tuple[int, int]]:
    return [(b, min(BLOCK, reps - b * BLOCK)) for b in range((reps + BLOCK - 1) // BLOCK)]


def _groups(cells: Cells) -> list[list[int]]:
    per_cell = BLOCK * max(1, cells.runs * cells.tasks)
    size = max(1, MAX_ELEMENTS // per_cell)
    order = list(range(len(cells.names)))
    return [order[i:i + size] for i in range(0, len(order), size)]


def bootstrap_statistics(cells: Cells, functions: Sequence, reps: int, seed: int) -> np.ndarray:
    """``(functions, cells, reps)``: each function of each cell's bootstrap samples, chunked over repetitions
    and groups of cells."""
    out = np.empty((len(functions), len(cells.names), reps))
    tasks = np.arange(cells.tasks)
    for which in _groups(cells):
        counts = cells.counts[which][:, None, :]  # (group, 1, tasks) broadcasts over repetitions
        for block, size in _blocks(reps):
            idx = _draw_indices(cells, which, size, seed, block)
            samples = cells.data[np.asarray(which)[:, None, None, None], idx, tasks]  # (group, reps, runs, tasks)
            start = block * BLOCK
            for f, function in enumerate(functions):
                out[f, which, start:start + size] = function(samples, counts)
    return out


# -- what the reports ask for -------------------------------------------------------------------------------

def aggregate_intervals(score_dict: Mapping[str, np.ndarray], reps: int, seed: int = 0, confidence: float = 0.95,
                        functions: Sequence = AGGREGATES) -> dict[str, np.ndarray]:
    """``{cell: (3, metrics)}``: rows point estimate, low, high of each of ``functions`` (default: rliable's
    median, IQM, mean, optimality gap) for every cell of ``score_dict`` (``(runs, tasks)``, NaN-padded)."""
    if not score_dict:
        return {}
    cells = stack(score_dict)
    points = np.array([[_exact(f, np.asarray(score_dict[name], dtype=float)) for f in functions]
                       for name in cells.names])  # (cells, metrics)
    low, high = _percentile_interval(bootstrap_statistics(cells, functions, reps, seed), confidence)
    single = (cells.counts <= 1).all(axis=1)  # one run per task: every resample is the sample itself
    low, high = np.where(single, points.T, low), np.where(single, points.T, high)
    return {name: np.stack([points[c], low[:, c], high[:, c]]) for c, name in enumerate(cells.names)}


def iqm_intervals(score_dict: Mapping[str, np.ndarray], reps: int, seed: int = 0, confidence: float = 0.95
                  ) -> dict[str, tuple[float, float, float]]:
    """``{cell: (iqm, low, high)}`` for every cell at once."""
    est = aggregate_intervals(score_dict, reps, seed, confidence, functions=(iqm,))
    return {name: (float(e[0, 0]), float(e[1, 0]), float(e[2, 0])) for name, e in est.items()}


def _wins(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(n, m)``: 1 where ``x_i > y_j``, 1/2 on ties (the Mann-Whitney U kernel)."""
    return (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])


def _resample_counts(n: int, reps: int, rng: np.random.Generator) -> np.ndarray:
    """``(reps, n)``: how often each of ``n`` runs is drawn in each resample (with replacement, ``n`` draws)."""
    draws = rng.integers(0, n, size=(reps, n)) + n * np.arange(reps)[:, None]
    return np.bincount(draws.ravel(), minlength=reps * n).reshape(reps, n).astype(float)


def improvement_intervals(pairs: Mapping[str, tuple[np.ndarray, np.ndarray]], reps: int, seed: int = 0,
                          confidence: float = 0.95) -> dict[str, tuple[float, float, float]]:
    """``{name: (P(X > Y), low, high)}`` for ``pairs[name] = (x: (n, tasks), y: (m, tasks))`` (NaN-padded):
    rliable's probability of improvement averaged over tasks, ``x`` and ``y`` resampled independently, each
    stratified by task. A resample of ``n`` runs is its draw counts ``c``; its P on a task is ``cx W cy / (n m)``
    with ``W`` the observed win matrix, one matrix product per task and block."""
    out = {}
    for name in sorted(pairs):
        x, y = (np.asarray(a, dtype=float) for a in pairs[name])
        if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
            raise ValueError(f"{name!r}: x and y must be (runs, tasks) with the same tasks; got {x.shape}, {y.shape}")
        columns = [(x[:, t][~np.isnan(x[:, t])], y[:, t][~np.isnan(y[:, t])]) for t in range(x.shape[1])]
        columns = [(a, b) for a, b in columns if len(a) and len(b)]
        if not columns:
            raise ValueError(f"{name!r}: no task has runs of both x and y")
        wins = [_wins(a, b) for a, b in columns]
        point = float(np.mean([w.mean() for w in wins]))
        stats = np.zeros(reps)
        for block, size in _blocks(reps):
            rx, ry = _generator(seed, name + "\0x", block), _generator(seed, name + "\0y", block)
            for (a, b), w in zip(columns, wins, strict=True):
                cx, cy = _resample_counts(len(a), size, rx), _resample_counts(len(b), size, ry)
                stats[block * BLOCK:block * BLOCK + size] += ((cx @ w) * cy).sum(axis=1) / (len(a) * len(b))
        stats /= len(columns)
        low, high = _percentile_interval(stats, confidence)
        out[name] = (point, float(low), float(high))
    return out


def performance_profiles(score_dict: Mapping[str, np.ndarray], taus: np.ndarray) -> dict[str, np.ndarray]:
    """``{cell: (len(taus),)}``: fraction of all runs x tasks scores above each threshold (rliable's run-score
    profile), every cell at once; NaN padding is no run."""
    if not score_dict:
        return {}
    cells = stack(score_dict)
    taus = np.asarray(taus, dtype=float)
    flat = cells.data.reshape(len(cells.names), -1)
    above = (flat[:, None, :] > taus[None, :, None]).sum(axis=-1)  # NaN > tau is False: no run counts nowhere
    return {name: above[c] / cells.counts[c].sum() for c, name in enumerate(cells.names)}
