"""The report's statistics against independent computations: scipy's trimmed mean and
Mann-Whitney U, and the exact bootstrap distribution enumerated over every possible resample."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.stats import mannwhitneyu, trim_mean

from spotbench.report.stats import (
    iqm,
    iqm_ci,
    normalized_iqm,
    probability_of_improvement,
    probability_of_improvement_ci,
)

INF, NAN = float("inf"), float("nan")


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 10, 20])
def test_iqm_is_scipys_trimmed_mean(n):
    x = np.random.default_rng(n).normal(size=n)
    assert iqm(x) == pytest.approx(trim_mean(x, 0.25))


def test_iqm_ranks_infinite_runs_instead_of_dropping_them():
    assert iqm([1, 2, 3, INF]) == 2.5  # rliable: trim_mean; dropping the inf would give 2.0
    assert iqm([1, 2, INF, INF]) == INF  # an infinite run in the middle half
    assert iqm([-INF, 1, 2, 3, 4, 5, 6, INF]) == 3.5


def test_no_data_is_nan_never_a_number():
    assert np.isnan(iqm([]))
    assert np.isnan(iqm([1.0, NAN, 3.0]))
    assert all(np.isnan(v) for v in iqm_ci([[1.0, NAN, 2.0]]))
    assert all(np.isnan(v) for v in iqm_ci([[], []]))
    assert np.isnan(probability_of_improvement([[1.0, NAN]], [[0.0, 1.0]]))
    assert all(np.isnan(v) for v in probability_of_improvement_ci([[1.0]], [[]]))


def _exact_distribution(tasks, statistic):
    """Every stratified resample (each task's runs drawn with replacement), equally likely."""
    per_task = [list(itertools.product(t, repeat=len(t))) for t in tasks]
    return np.array([statistic([v for part in combo for v in part]) for combo in itertools.product(*per_task)])


def _is_quantile(value, exact, q, tol=0.006):
    """`value` is a q-quantile of the discrete distribution `exact`, within tol in probability."""
    return np.mean(exact < value) <= q + tol and np.mean(exact <= value) >= q - tol


def test_stratified_bootstrap_ci_matches_the_exact_bootstrap_distribution():
    tasks = [[0.3, 1.1, 2.9], [10.0, 12.5], [5.0, 5.5, 9.0]]
    low, high = iqm_ci(tasks)
    exact = _exact_distribution(tasks, lambda runs: trim_mean(runs, 0.25))
    assert _is_quantile(low, exact, 0.025) and _is_quantile(high, exact, 0.975)
    # Stratified: every resample keeps 3 runs of each task, so the interval is far narrower than
    # resampling the 8 runs as one pool would give.
    pooled = np.array([v for t in tasks for v in t])
    pooled_draws = trim_mean(pooled[np.random.default_rng(0).integers(0, 8, (20_000, 8))], 0.25, axis=1)
    assert high - low < 0.8 * np.subtract(*np.percentile(pooled_draws, [97.5, 2.5]))


def test_bootstrap_bounds_reach_infinity_when_resamples_do():
    low, high = iqm_ci([[1.0, 2.0, INF, INF]])  # cost of transport with two robots standing still
    assert np.isfinite(low) and high == INF
    assert iqm_ci([[INF, INF, INF]]) == (INF, INF)


def test_the_interval_is_reproducible_and_fine_grained():
    tasks = [np.random.default_rng(1).normal(size=5), np.random.default_rng(2).normal(size=5)]
    assert iqm_ci(tasks) == iqm_ci(tasks)
    assert iqm_ci(tasks, seed=1) != iqm_ci(tasks)


@pytest.mark.parametrize("seed", range(5))
def test_probability_of_improvement_is_mann_whitney_u_over_nm(seed):
    rng = np.random.default_rng(seed)
    x_tasks = [rng.integers(0, 6, rng.integers(1, 8)).astype(float) for _ in range(3)]  # ties
    y_tasks = [rng.integers(0, 6, rng.integers(1, 8)).astype(float) for _ in range(3)]
    x_tasks[0][0], y_tasks[1][0] = INF, INF
    expected = np.mean(
        [mannwhitneyu(x, y, alternative="greater").statistic / (x.size * y.size) for x, y in zip(x_tasks, y_tasks)]
    )
    assert probability_of_improvement(x_tasks, y_tasks) == pytest.approx(expected)


def test_probability_of_improvement_ci_matches_the_exact_independent_bootstrap():
    x_tasks, y_tasks = [[1.0, 3.0, 4.0], [2.0, 2.0]], [[0.0, 2.0, 3.5], [1.0, 5.0]]
    low, high = probability_of_improvement_ci(x_tasks, y_tasks)
    draws = [list(itertools.product(t, repeat=len(t))) for t in (*x_tasks, *y_tasks)]
    exact = np.array([probability_of_improvement([xa, xb], [ya, yb]) for xa, xb, ya, yb in itertools.product(*draws)])
    assert _is_quantile(low, exact, 0.025) and _is_quantile(high, exact, 0.975)


def test_identical_algorithms_are_a_coin_flip():
    runs = [[1.0, 2.0, 3.0], [4.0, 4.0]]
    assert probability_of_improvement(runs, runs) == 0.5  # rliable's special case, from U itself


def test_a_one_value_reference_is_a_fixed_divisor():
    tasks, refs = [[1.0, 2.0, 3.0, 8.0], [2.0, 4.0, 6.0]], [[2.0], [4.0]]
    scaled = [[v / 2.0 for v in tasks[0]], [v / 4.0 for v in tasks[1]]]
    assert normalized_iqm(tasks, refs) == pytest.approx(iqm(sum(scaled, [])))
    low, high = iqm_ci(tasks, refs)
    exact = _exact_distribution(scaled, lambda runs: trim_mean(runs, 0.25))
    assert _is_quantile(low, exact, 0.025) and _is_quantile(high, exact, 0.975)


def test_a_resampled_reference_carries_its_uncertainty_into_the_interval():
    tasks, reference = [[1.0, 1.2, 0.9]], [0.5, 1.0, 1.5, 0.8]
    fixed = iqm_ci(tasks, [[iqm(reference)]])
    carried = iqm_ci(tasks, [reference])
    assert carried[1] - carried[0] > 2 * (fixed[1] - fixed[0])
    exact = _exact_distribution(
        [tasks[0], reference], lambda r: trim_mean(np.array(r[:3]) / trim_mean(r[3:], 0.25), 0.25)
    )
    assert _is_quantile(carried[0], exact, 0.025) and _is_quantile(carried[1], exact, 0.975)


def test_a_reference_that_is_not_positive_and_finite_normalizes_nothing():
    assert np.isnan(normalized_iqm([[1.0, 2.0]], [[0.0]]))
    assert all(np.isnan(v) for v in iqm_ci([[1.0, 2.0]], [[0.0, 0.0]]))
    assert all(np.isnan(v) for v in iqm_ci([[1.0, 2.0]], [[]]))
