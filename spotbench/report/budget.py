"""Whether each algorithm was still improving when its budget ran out, from its learning curves:
what says which verdicts could change with a larger budget (the paper's is 4 M env steps).

Per run, the change of the curve's evaluation return from the quarter of its points before last
to its last quarter (means of the points in each); per algorithm and scenario, the mean change
over runs with its standard error over runs (seed to seed). A mean change more than twice its
standard error above 0 is "still improving", more than twice below "declining", otherwise
"levelled off". The points of one curve share their evaluation episodes, so the change is not
blurred by which episodes were drawn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spotbench.report.data import StudyData

IMPROVING = "still improving"
DECLINING = "declining"
LEVELLED = "levelled off"
UNJUDGED = "not judged"


def quarter_change(curve: Sequence[dict[str, float]]) -> float | None:
    """Mean return of the curve's last quarter minus that of the quarter before; None for a
    curve of fewer than two points."""
    rows = sorted(curve, key=lambda r: r["env_steps"])
    q = len(rows) // 4 or 1
    if len(rows) < 2 * q or len(rows) < 2:
        return None
    last = [r["return_mean"] for r in rows[-q:]]
    before = [r["return_mean"] for r in rows[-2 * q : -q]]
    return float(np.mean(last) - np.mean(before))


@dataclass(frozen=True)
class Trend:
    changes: tuple[float, ...]
    """One per run whose curve has at least two points."""

    @property
    def mean(self) -> float:
        return float(np.mean(self.changes)) if self.changes else float("nan")

    @property
    def se(self) -> float:
        """Standard error of the mean over runs; NaN with fewer than two."""
        n = len(self.changes)
        return float(np.std(self.changes, ddof=1) / math.sqrt(n)) if n >= 2 else float("nan")

    @property
    def status(self) -> str:
        if len(self.changes) < 2 or not math.isfinite(self.se):
            return UNJUDGED
        if self.mean - 2 * self.se > 0:
            return IMPROVING
        if self.mean + 2 * self.se < 0:
            return DECLINING
        return LEVELLED


def trend(data: StudyData, algo: str, scenario: str) -> Trend:
    changes = []
    for seed in range(data.spec.seeds):
        run = data.runs.get((algo, scenario, seed))
        change = quarter_change(run.curve) if run is not None else None
        if change is not None and math.isfinite(change):
            changes.append(change)
    return Trend(tuple(changes))


def changing(data: StudyData, algos: Sequence[str], scenarios: Sequence[str]) -> list[str]:
    """'SAC still improving (flat-contact)', ... for every algorithm whose curve was still moving
    at the end in one of `scenarios`."""
    out = []
    for algo in algos:
        for sc in scenarios:
            status = trend(data, algo, sc).status
            if status in (IMPROVING, DECLINING):
                out.append(f"{algo.upper()} {status} ({sc})")
    return out


def budget_note(data: StudyData, algos: Sequence[str], scenarios: Sequence[str]) -> str:
    """The claims table's cell: could this verdict change with a larger budget?"""
    moving = changing(data, algos, scenarios)
    if moving:
        return "could change: " + ", ".join(moving)
    statuses = {trend(data, a, sc).status for a in algos for sc in scenarios}
    if UNJUDGED in statuses:
        return "not judged (fewer than 2 runs with a curve)"
    return "less likely to change: every curve levelled off"
