"""Aggregate statistics the paper lacks, with the definitions of rliable (Agarwal et al., 2021,
"Deep RL at the edge of the statistical precipice"), written here in a few lines of numpy rather
than taking rliable and its dependency tree:

- interquartile mean (IQM): the mean of the middle 50 % of scores (25 % trimmed each side);
- stratified bootstrap CI: resample runs with replacement within each task (scenario), recompute
  the aggregate, take the 2.5 and 97.5 percentiles;
- probability of improvement P(X > Y): per task, the chance that a run of X beats a run of Y
  (ties count half: the Mann-Whitney U statistic over n*m), averaged over tasks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.stats import trim_mean

BOOTSTRAP_SAMPLES = 2000


def iqm(scores: Sequence[float]) -> float:
    x = np.asarray(scores, dtype=float)
    x = x[np.isfinite(x)]
    return float(trim_mean(x, 0.25)) if x.size else float("nan")


def stratified_bootstrap_ci(tasks: Sequence[Sequence[float]], statistic: Callable[[np.ndarray], float] = iqm, samples: int = BOOTSTRAP_SAMPLES, seed: int = 0) -> tuple[float, float]:
    """95 % CI of statistic(all runs) when each task's runs are resampled with replacement."""
    rng = np.random.default_rng(seed)
    arrays = [np.asarray(t, dtype=float) for t in tasks if len(t)]
    if not arrays:
        return float("nan"), float("nan")
    values = np.empty(samples)
    for i in range(samples):
        values[i] = statistic(np.concatenate([a[rng.integers(0, a.size, a.size)] for a in arrays]))
    low, high = np.nanpercentile(values, [2.5, 97.5])
    return float(low), float(high)


def probability_of_improvement(x_tasks: Sequence[Sequence[float]], y_tasks: Sequence[Sequence[float]]) -> float:
    """P(X > Y), averaged over paired tasks."""
    per_task = []
    for x, y in zip(x_tasks, y_tasks):
        x, y = np.asarray(x, dtype=float)[:, None], np.asarray(y, dtype=float)[None, :]
        if x.size and y.size:
            per_task.append(float(np.mean((x > y) + 0.5 * (x == y))))
    return float(np.mean(per_task)) if per_task else float("nan")


def probability_of_improvement_ci(x_tasks: Sequence[Sequence[float]], y_tasks: Sequence[Sequence[float]], samples: int = BOOTSTRAP_SAMPLES, seed: int = 0) -> tuple[float, float]:
    """Stratified bootstrap CI of P(X > Y): both algorithms' runs resampled within each task."""
    rng = np.random.default_rng(seed)
    xs = [np.asarray(t, dtype=float) for t in x_tasks]
    ys = [np.asarray(t, dtype=float) for t in y_tasks]
    values = np.empty(samples)
    for i in range(samples):
        values[i] = probability_of_improvement([x[rng.integers(0, x.size, x.size)] for x in xs], [y[rng.integers(0, y.size, y.size)] for y in ys])
    low, high = np.nanpercentile(values, [2.5, 97.5])
    return float(low), float(high)
