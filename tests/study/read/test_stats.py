"""study/read/stats.py: the vectorised stratified bootstrap agrees with rliable; helpers are exact."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from study.read import bootstrap
from study.read.stats import (
    bootstrap_iqm,
    interval_estimates,
    iqm,
    iqm_intervals,
    performance_profile,
    probability_of_improvement,
)


@pytest.mark.parametrize("n", [1, 3, 4, 7, 10, 40, 101])
def test_vectorised_iqm_equals_scipy_trim_mean(n):
    x = np.random.default_rng(n).normal(size=(5, n, 1))  # five resamples of n runs of one task
    np.testing.assert_allclose(bootstrap.iqm(x, np.full((5, 1), n)), sps.trim_mean(x[..., 0], 0.25, axis=1))
    assert bootstrap.iqm(x[0], np.array([n])) == pytest.approx(iqm(x[0]))


def test_vectorised_bootstrap_agrees_with_rliable_within_monte_carlo_error():
    rng = np.random.default_rng(7)
    scores = np.column_stack([rng.beta(2, 5, 10), rng.beta(5, 2, 10), rng.uniform(0, 1, 10)])
    reps = 2000
    _, rl_low, rl_high = iqm_intervals({"a": scores}, reps=reps, seed=3)["a"]
    ours = np.array([bootstrap_iqm(scores, reps=reps, seed=s)[1:] for s in range(30)])
    # Monte-Carlo spread of an interval endpoint at this many repetitions, measured on our estimator.
    spread = ours.std(axis=0, ddof=1)
    mean = ours.mean(axis=0)
    assert abs(mean[0] - rl_low) < 4 * spread[0] + 1e-9
    assert abs(mean[1] - rl_high) < 4 * spread[1] + 1e-9
    assert bootstrap_iqm(scores, reps=reps)[0] == pytest.approx(iqm(scores))


def test_bootstrap_is_stratified_per_task():
    # Task 0 always scores 0, task 1 always 1: a stratified resample keeps half of each, so the IQM never moves.
    scores = np.column_stack([np.zeros(8), np.ones(8)])
    point, low, high = bootstrap_iqm(scores, reps=500)
    assert point == low == high == 0.5


def test_bootstrap_is_reproducible_and_leaves_global_rng_alone():
    scores = np.random.default_rng(0).random((6, 2))
    np.random.seed(123)
    before = np.random.random()
    np.random.seed(123)
    a = interval_estimates({"x": scores, "y": scores * 0.5}, reps=300, seed=5)
    b = interval_estimates({"y": scores * 0.5, "x": scores}, reps=300, seed=5)
    assert a == b
    assert np.random.random() == before


def test_single_run_has_a_degenerate_interval_and_bad_shapes_raise():
    assert bootstrap_iqm(np.array([[0.3, 0.5]])) == (0.4, 0.4, 0.4)
    with pytest.raises(ValueError, match="runs, tasks"):
        bootstrap_iqm(np.zeros(3))
    with pytest.raises(ValueError, match="valid: vectorised, rliable"):
        interval_estimates({"x": np.zeros((2, 2))}, method="magic")


def test_performance_profile_and_probability_of_improvement():
    x = np.array([[0.2, 0.4], [0.6, 0.8]])
    np.testing.assert_allclose(performance_profile(x, [0.0, 0.5, 0.9]), [1.0, 0.5, 0.0])
    point, low, high = probability_of_improvement(x + 1, x, reps=200)
    assert point == low == high == 1.0
    assert probability_of_improvement(x, x, reps=200)[0] == pytest.approx(0.5)
