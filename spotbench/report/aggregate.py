"""The numbers the report's tables and figures share: per-run scores gathered into tasks (one per
scenario), and their IQM with its confidence interval, raw or normalized to a reference."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from spotbench.report.data import StudyData, own_condition
from spotbench.report.stats import iqm, iqm_ci, normalized_iqm

OPEN_LOOP = "open-loop"


@dataclass(frozen=True)
class Estimate:
    """An IQM over runs and its 95 % stratified-bootstrap interval; NaN throughout for no data."""

    value: float
    low: float
    high: float

    @property
    def has_data(self) -> bool:
        return not np.isnan(self.value)


def tasks(
    data: StudyData, algo: str, metric: str, scenarios: list[str], condition: Callable[[str], str] = own_condition
) -> list[list[float]]:
    """Per scenario, one `metric` value per run of `algo` evaluated in condition(scenario)."""
    return [data.scores(algo, sc, condition(sc), metric) for sc in scenarios]


def estimate(runs: list[list[float]]) -> Estimate:
    values = [v for t in runs for v in t]
    return Estimate(iqm(values), *iqm_ci(runs))


def references(data: StudyData, metric: str, reference: str) -> list[list[float]]:
    """Per scenario, what `metric` is normalized by: the open-loop gait's single value (one
    deterministic policy on the runs' evaluation episodes: a fixed number) or an algorithm's runs
    (resampled in the bootstrap, so that the interval carries their spread)."""
    if reference == OPEN_LOOP:
        return [[data.open_loop_score(sc, own_condition(sc), metric)] for sc in data.scenarios]
    return tasks(data, reference, metric, data.scenarios)


def normalized(data: StudyData, metric: str, reference: str) -> dict[str, Estimate]:
    """Per algorithm: IQM over all runs of run / reference in the same scenario, with its CI.
    NaN (no estimate) when a scenario's reference is not positive and finite, e.g. Σu² of the
    open-loop gait, which is 0."""
    refs = references(data, metric, reference)
    out = {}
    for algo in data.spec.algos:
        runs = tasks(data, algo, metric, data.scenarios)
        out[algo] = Estimate(normalized_iqm(runs, refs), *iqm_ci(runs, refs))
    return out
