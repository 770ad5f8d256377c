"""study/read/bootstrap.py, the one estimator behind every interval of the reports, held to rliable on the
published DrQ-v2 curves (real score matrices): the same point estimates, intervals within the bootstrap's own
noise of ``rliable.library.get_interval_estimates`` at the same repetitions. (The simulated paper grid: the
dress rehearsal, tests/study/test_rehearsal.py.)"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from rliable import library as rly
from rliable import metrics
from scipy import stats as sps

from study.read import bootstrap
from study.read.stats import seeded_global_numpy
from tests.conftest import SHARED

CURVES = SHARED / "reference" / "drqv2-curves"
needs_curves = pytest.mark.skipif(not CURVES.is_dir(), reason="the published DrQ-v2 curves (../shared) are not here")


def rliable_estimates(score_dict, func, reps: int, seed: int = 0):
    """rliable's own interval estimates, seeded as rliable needs (its bootstrap draws from numpy's global RNG)."""
    with seeded_global_numpy(seed), warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return rly.get_interval_estimates(score_dict, func, reps=reps, random_state=np.random.RandomState(seed))


def rliable_four(x):
    return np.array([metrics.aggregate_median(x), metrics.aggregate_iqm(x), metrics.aggregate_mean(x),
                     metrics.aggregate_optimality_gap(x)])


def assert_within_bootstrap_noise(score_dict, reps: int, seeds: int = 20, sigmas: float = 6.0):
    """Every cell's four points equal rliable's; each interval endpoint of rliable's one run lies within
    ``sigmas`` Monte-Carlo standard deviations of the mean of ours over ``seeds`` seeds (the spread of one
    endpoint at ``reps`` repetitions, measured on ours: rliable's one draw has that spread, our mean a
    ``seeds``-th of its variance). An error in the estimator (a paired or unstratified resample, another
    percentile) moves endpoints by a good part of the interval's width, tens of these spreads."""
    points, intervals = rliable_estimates(score_dict, rliable_four, reps)
    ours = np.stack([np.stack([bootstrap.aggregate_intervals(score_dict, reps, seed=s)[c] for c in sorted(score_dict)])
                     for s in range(seeds)])  # (seeds, cells, 3, metrics)
    for i, cell in enumerate(sorted(score_dict)):
        np.testing.assert_array_equal(ours[0, i, 0], points[cell])  # rliable's point estimates, to the last bit
        mean, spread = ours[:, i, 1:].mean(axis=0), ours[:, i, 1:].std(axis=0, ddof=1)
        gap = np.abs(intervals[cell] - mean)
        assert (gap <= sigmas * np.sqrt(1 + 1 / seeds) * spread + 1e-12).all(), (cell, intervals[cell], mean, spread)


def drqv2_finals(frame: int) -> pd.DataFrame:
    """Each published DrQ-v2 run's return at its last evaluation at or before ``frame``, normalised by 1000."""
    curves = pd.concat([pd.read_csv(p) for p in sorted(CURVES.glob("dmc_*.csv"))], ignore_index=True)
    curves = curves[curves.frame <= frame].sort_values("frame")
    return curves.groupby(["task", "seed"], as_index=False).last().assign(score=lambda d: d.episode_reward / 1000)


def drqv2_matrix(frame: int, runs: int | None = None) -> np.ndarray:
    """``(seeds, 24 tasks)``: the first ``runs`` seeds of every task (rectangular), or all of them NaN-padded."""
    finals = drqv2_finals(frame)
    columns = [g.sort_values("seed").score.to_numpy()[:runs] for _, g in finals.groupby("task", sort=True)]
    out = np.full((max(map(len, columns)), len(columns)), np.nan)
    for t, c in enumerate(columns):
        out[:len(c), t] = c
    return out


@needs_curves
def test_drqv2_curves_agree_with_rliable():
    cells = {"500k": drqv2_matrix(500_000, runs=8), "1M": drqv2_matrix(1_000_000, runs=8)}
    assert cells["1M"].shape == (8, 24) and not np.isnan(cells["1M"]).any()
    assert_within_bootstrap_noise(cells, reps=2000)


@needs_curves
def test_drqv2_probability_of_improvement_agrees_with_rliable():
    # half of the tasks: rliable's Mann-Whitney U per task and repetition is the slow part of this test
    x, y = drqv2_matrix(1_000_000, runs=8)[:, ::2], drqv2_matrix(500_000, runs=8)[:, ::2]
    reps = 400
    (point,), ((low,), (high,)) = (a["xy"] for a in rliable_estimates(
        {"xy": (x, y)}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps))
    assert_improvement_within_bootstrap_noise(x, y, point, low, high, reps)


def assert_improvement_within_bootstrap_noise(x, y, point, low, high, reps: int, seeds: int = 20,
                                              sigmas: float = 6.0):
    """rliable's probability of improvement of ``x`` over ``y`` (point, low, high) against ours, as
    :func:`assert_within_bootstrap_noise`."""
    ours = np.array([bootstrap.improvement_intervals({"xy": (x, y)}, reps, seed=s)["xy"] for s in range(seeds)])
    assert ours[0, 0] == pytest.approx(point, abs=1e-15)
    mean, spread = ours[:, 1:].mean(axis=0), ours[:, 1:].std(axis=0, ddof=1)
    gap = np.abs(np.array([low, high]) - mean)
    assert (gap <= sigmas * np.sqrt(1 + 1 / seeds) * spread + 1e-12).all(), (low, high, mean, spread)


@needs_curves
def test_a_ragged_cell_resamples_each_task_among_its_own_runs():
    """The published curves have 8 to 10 seeds per task: NaN-padded, each task keeps its own number of runs in
    every resample (so the statistics of a resample are those of a matrix with exactly those counts)."""
    m = drqv2_matrix(1_000_000)
    counts = (~np.isnan(m)).sum(axis=0)
    assert counts.min() < counts.max()
    (point,), (low,), (high,) = bootstrap.aggregate_intervals({"c": m}, 500, functions=(bootstrap.iqm,))["c"]
    assert point == pytest.approx(sps.trim_mean(m[~np.isnan(m)], 0.25)) and low < point < high
    cells = bootstrap.stack({"c": m})
    idx = bootstrap._draw_indices(cells, [0], 50, seed=0, block=0)
    np.testing.assert_array_equal((idx[0] < cells.runs).sum(axis=1), np.broadcast_to(counts, (50, 24)))


def stratified_loop_bootstrap(columns: list[np.ndarray], statistic, reps: int, seed: int) -> np.ndarray:
    """An independent stratified bootstrap, one resample at a time: each task's runs drawn with replacement
    among themselves (their own count), ``statistic`` of the list of resampled columns."""
    rng = np.random.default_rng(seed)
    return np.array([statistic([rng.choice(c, size=len(c), replace=True) for c in columns]) for _ in range(reps)])


def test_a_ragged_cells_interval_is_the_stratified_bootstraps_not_a_pooled_one():
    """A cell of 2 runs on one task and 6 on another (NaN-padded): the mean-of-task-means and IQM intervals are
    those of a plain loop that resamples each task among its own runs, within Monte-Carlo noise (4000
    repetitions each); resampling the cell's rows jointly (pooled, padding drawn as runs) gives other intervals."""
    a, b = np.array([0.0, 10.0]), np.array([20.0, 21.0, 22.0, 23.0, 30.0, 40.0])
    m = np.full((6, 2), np.nan)
    m[:2, 0], m[:, 1] = a, b
    reps = 4000
    ours = bootstrap.aggregate_intervals({"ragged": m}, reps, seed=3,
                                         functions=(bootstrap.mean_of_means, bootstrap.iqm))["ragged"]
    statistics = {0: lambda cols: np.mean([c.mean() for c in cols]),
                  1: lambda cols: sps.trim_mean(np.concatenate(cols), 0.25)}
    for k, statistic in statistics.items():
        loop = stratified_loop_bootstrap([a, b], statistic, reps, seed=11)
        low, high = np.percentile(loop, [2.5, 97.5])
        assert ours[0, k] == pytest.approx(statistic([a, b]))
        assert ours[1, k] == pytest.approx(low, abs=0.75) and ours[2, k] == pytest.approx(high, abs=0.75), (
            k, ours[:, k], (low, high))


def test_metrics_equal_rliables_on_every_resample_shape():
    """The vectorised metrics of (..., runs, tasks) arrays are rliable's functions, row by row (float rounding)."""
    x = np.random.default_rng(1).beta(2, 3, size=(7, 10, 3)) * 1.3  # some above the optimality threshold 1
    counts = np.full((7, 3), 10)
    for ours, theirs in zip(bootstrap.AGGREGATES, [metrics.aggregate_median, metrics.aggregate_iqm,
                                                   metrics.aggregate_mean, metrics.aggregate_optimality_gap],
                            strict=True):
        np.testing.assert_allclose(ours(x, counts), [theirs(row) for row in x], rtol=1e-13)


def test_chunking_order_and_padding_change_nothing(monkeypatch):
    rng = np.random.default_rng(2)
    cells = {f"c{i}": rng.random((6, 2)) for i in range(5)}
    full = bootstrap.aggregate_intervals(cells, 1200, seed=4)
    monkeypatch.setattr(bootstrap, "MAX_ELEMENTS", 1)  # one cell per group
    assert all((bootstrap.aggregate_intervals(cells, 1200, seed=4)[c] == full[c]).all() for c in cells)
    alone = bootstrap.aggregate_intervals({"c3": cells["c3"]}, 1200, seed=4)["c3"]
    padded = np.vstack([np.full((2, 2), np.nan), cells["c3"]])  # NaN (no run) anywhere in a column
    assert (alone == full["c3"]).all()
    np.testing.assert_allclose(bootstrap.aggregate_intervals({"c3": padded}, 1200, seed=4)["c3"], alone, rtol=1e-13)
    assert not (bootstrap.aggregate_intervals(cells, 1200, seed=5)["c3"] == alone).all()


def test_global_rng_is_untouched_and_pairs_resample_independently():
    x = np.random.default_rng(3).random((10, 2))
    np.random.seed(9)
    before = np.random.random()
    np.random.seed(9)
    point, low, high = bootstrap.improvement_intervals({"same": (x, x)}, 1000)["same"]
    assert np.random.random() == before
    # x against itself: a paired resample would always give 1/2; independent ones spread around it
    assert point == 0.5 and low < 0.45 and high > 0.55
    assert bootstrap.improvement_intervals({"up": (x + 2, x)}, 300)["up"] == (1.0, 1.0, 1.0)


def test_performance_profiles_count_the_scores_above_each_threshold_and_padding_is_no_run():
    """Worked out by hand: three scores (0.1, 0.5, 0.9; the NaN is no run), above 0, 0.5 and 1."""
    profiles = bootstrap.performance_profiles({"c": np.array([[0.1, 0.5], [0.9, np.nan]])}, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(profiles["c"], [1.0, 1 / 3, 0.0])
    assert bootstrap.performance_profiles({}, np.array([0.5])) == {}
