"""Aggregate statistics the paper lacks, with the definitions of rliable (Agarwal et al., 2021,
"Deep RL at the edge of the statistical precipice", rliable/metrics.py and library.py):

- interquartile mean (IQM): scipy.stats.trim_mean(scores, 0.25) over all runs of all tasks (the
  lowest and highest int(n/4) runs dropped, the rest averaged), as rliable's aggregate_iqm;
- stratified bootstrap CI: the runs of each task (scenario) resampled with replacement, the
  aggregate recomputed, the 2.5 and 97.5 percentiles of 50,000 resamples (rliable's reps and
  'percentile' method);
- probability of improvement P(X > Y): per task the Mann-Whitney U statistic of X's runs against
  Y's over n*m (a tie counts half), averaged over tasks; its CI resamples X's and Y's runs
  independently within each task (rliable's StratifiedIndependentBootstrap).

rliable itself is not a dependency: it pulls in arch, statsmodels, pandas and seaborn for these
few lines and draws from numpy's global random state; tests/test_stats.py checks this module
against scipy.stats.trim_mean, scipy.stats.mannwhitneyu and a plain-loop stratified bootstrap.

What a non-finite score means (the same in every function here):

- +inf or -inf is a measurement, the most extreme one there is: the cost of transport of a robot
  that made no forward progress is +inf (energy spent, no metre gained). It is ranked, never
  dropped: the IQM trims it like any other extreme run (iqm([1, 2, 3, inf]) == 2.5) and is itself
  infinite only when infinite runs reach the middle half; a bootstrap bound is infinite when
  enough resamples are; P(X > Y) counts inf above every finite value and tied with itself.
- NaN means no measurement. It is never averaged away: a NaN score makes the result NaN, which
  the report prints as "no data" and names. Tasks without any run are left out of an aggregate,
  and an aggregate of nothing is NaN.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.stats import trim_mean

BOOTSTRAP_SAMPLES = 50_000
"""rliable's default, kept: vectorised, one interval over 5 runs takes ~10 ms here (20 runs ~80 ms),
so there is no reason to take fewer. The resampled 2.5 % quantile then sits within
sqrt(0.025 * 0.975 / 50,000) ~ 0.07 percentage points of the exact bootstrap quantile."""
CONFIDENCE = 0.95
_CHUNK = 1 << 21
"""Resampled values held in memory at once (16 MiB of float64), whatever the runs count."""

Tasks = Sequence[Sequence[float]]
"""One sequence of per-run scores per task (scenario); tasks may hold different numbers of runs."""


def iqm(scores: Sequence[float]) -> float:
    """Interquartile mean: scipy.stats.trim_mean(scores, 0.25); NaN for no scores or a NaN score."""
    x = np.asarray(scores, dtype=float).ravel()
    if x.size == 0 or np.isnan(x).any():
        return float("nan")
    return float(trim_mean(x, 0.25))


def _iqm_rows(samples: np.ndarray) -> np.ndarray:
    """IQM of each row (one bootstrap resample per row)."""
    with np.errstate(invalid="ignore"):  # +inf and -inf both in a middle half: NaN, undefined
        return trim_mean(samples, 0.25, axis=1)


def _arrays(tasks: Tasks) -> list[np.ndarray]:
    return [np.asarray(t, dtype=float).ravel() for t in tasks]


def _percentile_interval(values: np.ndarray) -> tuple[float, float]:
    """numpy's default ('linear') percentiles, except that interpolating towards an infinite
    neighbour gives that infinity instead of NaN (inf - inf)."""
    if values.size == 0 or np.isnan(values).any():
        return float("nan"), float("nan")
    x = np.sort(values)
    out = []
    for q in ((1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2):
        h = (x.size - 1) * q
        lo, hi = int(np.floor(h)), int(np.ceil(h))
        frac = h - lo
        if x[lo] == x[hi] or frac == 0:
            out.append(float(x[lo]))
        else:
            out.append(float(x[lo] + (x[hi] - x[lo]) * frac))
    return out[0], out[1]


def _bootstrap(
    replicate: Callable[[np.random.Generator, int], np.ndarray], width: int, samples: int, seed: int
) -> np.ndarray:
    """`samples` values of the statistic, drawn `replicate(rng, k)` k at a time so that k * width
    resampled values fit in _CHUNK."""
    rng = np.random.default_rng(seed)
    step = max(1, _CHUNK // max(1, width))
    return np.concatenate([replicate(rng, min(step, samples - start)) for start in range(0, samples, step)])


def _resample(rng: np.random.Generator, runs: np.ndarray, k: int) -> np.ndarray:
    """k resamples with replacement of `runs`, one per row."""
    return runs[rng.integers(0, runs.size, (k, runs.size))]


def normalized_iqm(tasks: Tasks, references: Tasks) -> float:
    """IQM over all runs of run / IQM(its task's reference runs), over the tasks with runs. A
    reference of one value (a deterministic policy's) is a fixed number; NaN when a reference is
    not positive and finite."""
    pairs = [(a, iqm(r)) for a, r in zip(_arrays(tasks), references) if a.size]
    if not pairs or not all(np.isfinite(r) and r > 0 for _, r in pairs):
        return float("nan")
    return iqm(np.concatenate([a / r for a, r in pairs]))


def iqm_ci(
    tasks: Tasks, references: Tasks | None = None, samples: int = BOOTSTRAP_SAMPLES, seed: int = 0
) -> tuple[float, float]:
    """95 % stratified bootstrap CI of the IQM over all runs of all tasks.

    With `references` (one sequence per task), of normalized_iqm instead: each resample also
    resamples the reference's runs of the same task, so the interval carries the reference's
    uncertainty too (none for a one-value reference)."""
    runs = _arrays(tasks)
    refs: list[np.ndarray | None] = list(_arrays(references)) if references is not None else [None] * len(runs)
    pairs = [(a, r) for a, r in zip(runs, refs) if a.size]
    if not pairs:
        return float("nan"), float("nan")
    if references is None:
        point = iqm(np.concatenate(runs))
    else:
        point = normalized_iqm([a for a, _ in pairs], [r for _, r in pairs])
    if np.isnan(point):
        return float("nan"), float("nan")

    def replicate(rng: np.random.Generator, k: int) -> np.ndarray:
        parts = []
        for a, ref in pairs:
            part = _resample(rng, a, k)
            parts.append(part if ref is None else part / _iqm_rows(_resample(rng, ref, k))[:, None])
        return _iqm_rows(np.concatenate(parts, axis=1))

    width = sum(a.size + (0 if r is None else r.size) for a, r in pairs)
    return _percentile_interval(_bootstrap(replicate, width, samples, seed))


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(x > y) with ties half, along the last axis of x (..., n) and y (..., m)."""
    a, b = x[..., :, None], y[..., None, :]
    return ((a > b).sum(axis=(-2, -1)) + 0.5 * (a == b).sum(axis=(-2, -1))) / (x.shape[-1] * y.shape[-1])


def _paired(x_tasks: Tasks, y_tasks: Tasks) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """The tasks where both have runs; None when a score is NaN (no data)."""
    pairs = [(x, y) for x, y in zip(_arrays(x_tasks), _arrays(y_tasks)) if x.size and y.size]
    return None if any(np.isnan(x).any() or np.isnan(y).any() for x, y in pairs) else pairs


def probability_of_improvement(x_tasks: Tasks, y_tasks: Tasks) -> float:
    """P(X > Y): per task U / (n m) of X's runs against Y's, averaged over the tasks where both ran."""
    pairs = _paired(x_tasks, y_tasks)
    if not pairs:
        return float("nan")
    return float(np.mean([_improvement(x, y) for x, y in pairs]))


def probability_of_improvement_ci(
    x_tasks: Tasks, y_tasks: Tasks, samples: int = BOOTSTRAP_SAMPLES, seed: int = 0
) -> tuple[float, float]:
    """95 % CI of P(X > Y), X's and Y's runs resampled independently within each task."""
    pairs = _paired(x_tasks, y_tasks)
    if not pairs:
        return float("nan"), float("nan")

    def replicate(rng: np.random.Generator, k: int) -> np.ndarray:
        return np.mean([_improvement(_resample(rng, x, k), _resample(rng, y, k)) for x, y in pairs], axis=0)

    width = max(x.size * y.size for x, y in pairs)
    return _percentile_interval(_bootstrap(replicate, width, samples, seed))
