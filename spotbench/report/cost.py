"""The report's cost section: what training each run took, per algorithm and scenario, from the
wall time and CPU that every finished run records (train/rundir.py's status.json). The paper
gives no compute figures; a reader who wants to extend a study, or to choose an algorithm for a
small machine, needs them. Only recorded numbers are shown, never this machine's estimates: the
report is the same wherever it is built."""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from spotbench.machine import describe
from spotbench.report.data import RunCost, StudyData
from spotbench.report.markdown import fmt, table
from spotbench.study.estimate import duration


def cost_section(data: StudyData, out: Path) -> list[str]:
    lines = [
        "## What it cost: training wall time",
        "",
        "Each run's wall time as it ran (its status.json): training with its learning-curve evaluations, summed over "
        "the parts of a resumed run, without the final evaluations or the checks in another engine and under stress. "
        "Core-hours are wall time × the cores the run kept busy (ARS and PPO: their environment workers; SAC: one). "
        "A wall time is the machine's and its load's as much as the algorithm's (a study runs as many runs at once as "
        "its cores allow, and other work may have run beside them): `python benchmarks/training_speed.py` measures "
        "rates on an idle machine, and "
        "`spotbench study --dry-run` plans from them.",
        "",
    ]
    rows = []
    for algo in data.spec.algos:
        per_algo: list[RunCost] = []
        for sc in data.scenarios:
            costs = [run.cost for (a, s, _), run in data.runs.items() if a == algo and s == sc]
            per_algo += costs
            rows.append([algo.upper(), sc, *_cells(costs)])
        if len(data.scenarios) > 1:
            rows.append([algo.upper(), "all scenarios", *_cells(per_algo)])
    everything = [run.cost for run in data.runs.values()]
    rows.append(["all", "all scenarios", *_cells(everything)])
    rows.append(["open-loop gait", "all scenarios", "—", "no training", "0"])
    header = ["policy", "scenario", "runs", "wall time per run: median (range)", "core-hours"]
    return lines + table(header, rows) + [f"- {_cpus(everything)}", ""]


def _cells(costs: Sequence[RunCost]) -> list[str]:
    """Runs, median wall time with its range, and core-hours ('no data' unless every run has both
    its wall time and its cores: a partial sum would read as the whole)."""
    walls = sorted(c.wall_s for c in costs if not math.isnan(c.wall_s))
    if not walls:
        return [str(len(costs)), "no data", "no data"]
    low, high = duration(walls[0]), duration(walls[-1])
    span = low if low == high else f"{low} to {high}"
    runs = str(len(costs)) + (f" ({len(costs) - len(walls)} without a wall time)" if len(walls) < len(costs) else "")
    complete = len(walls) == len(costs) and all(c.cores is not None for c in costs)
    core_hours = fmt(sum(c.wall_s * (c.cores or 0) for c in costs) / 3600) if complete else "no data"
    return [runs, f"{duration(statistics.median(walls))} ({span})", core_hours]


def _cpus(costs: Sequence[RunCost]) -> str:
    """Which CPUs finished the runs, most runs first."""
    counts = Counter(describe(c.cpu) if c.cpu is not None else None for c in costs)
    recorded = sorted(((n, cpu) for cpu, n in counts.items() if cpu is not None), key=lambda t: (-t[0], t[1]))
    parts = [f"{cpu}: {n} run{'s' if n > 1 else ''}" for n, cpu in recorded]
    if counts.get(None):
        n = counts[None]
        parts.append(f"not recorded (made before spotbench recorded it): {n} run{'s' if n > 1 else ''}")
    return "The CPU that finished each run: " + "; ".join(parts) + "."
