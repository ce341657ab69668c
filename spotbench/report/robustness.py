"""The report's robustness section: the stress suite's results (`spotbench stress STUDY_DIR`,
RUN/eval/stress.json and open-loop/<scenario>/eval/stress.json) measured as the field reports
them (rliable: IQM over seeds, stratified-bootstrap 95 % CIs, probability of improvement), and
the paper's robustness conclusions judged as the other claims are (report/claims.py's verdict and
leave-one-out).

- A run's *robustness curve* in a family: its return at each level over its own nominal return
  on the same episodes (1 = nothing lost), with the nominal level as the first point (a signed
  family, the centre-of-mass shift, has it in the middle). Its fall rate likewise.
- A run's *robustness* in a family: the area under that curve over the family's range divided by
  the range (trapezoids): the mean normalized return over the family's levels, 1 when nothing is
  lost, 0 when nothing is kept. Over several families, the mean of theirs.
- A run whose nominal return is not positive has no normalized return and is left out (the
  section says how many).

The four claims (ROBUSTNESS_CLAIMS) say which families each one reads: "sensing noise" is the
sensing group (IMU noise, observation delay, stuck readings); "terrain variation" is the rough
ground family (rougher ground, and for flat-trained policies the rough ground itself); "noise and
randomization" is the sensing group and the families that carry a randomized parameter past its
training range (battery voltage, payload on the link masses, foot friction); "most practical for
deployment" is read as the most robust over all families. A claim that one algorithm is the most
robust is supported when its robustness beats every other's with a probability-of-improvement CI
above 0.5, pooled over the study's scenarios.

Reads JSON, draws PNGs: no simulator import (spotbench/evaluate/stress_families.py is the light
list of families).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spotbench.errors import UsageError  # noqa: E402
from spotbench.evaluate.stress_families import FAMILIES, FAMILY, GROUPS, RESULT_FILE  # noqa: E402
from spotbench.fileio import read_json  # noqa: E402
from spotbench.report.aggregate import OPEN_LOOP, Estimate, estimate  # noqa: E402
from spotbench.report.budget import budget_note  # noqa: E402
from spotbench.report.claims import (  # noqa: E402
    BOOTSTRAP_SAMPLES,
    MIN_SEEDS_FOR_VERDICT,
    ClaimRow,
    Seeded,
    _judge,
    leave_one_out,
)
from spotbench.report.data import Provenance, StudyData, provenance_of  # noqa: E402
from spotbench.report.figures import COLORS, _finite, _save  # noqa: E402
from spotbench.report.markdown import fmt, fmt_estimate, fmt_probability, table  # noqa: E402
from spotbench.report.provenance import (  # noqa: E402
    describe,
    different_code,
    evaluation_code,
    foreign_evaluations,
)
from spotbench.report.stats import probability_of_improvement, probability_of_improvement_ci  # noqa: E402
from spotbench.study.layout import open_loop_dir, run_dir  # noqa: E402

Key = tuple[str, str, int]
"""(algorithm, scenario, seed) of a run."""


@dataclass(frozen=True)
class Curve:
    """One walker's robustness curve in one family: levels (the nominal among them, at 1) and the
    normalized return and fall rate at each."""

    levels: tuple[float, ...]
    normalized: tuple[float, ...]
    falls: tuple[float, ...]

    @property
    def area(self) -> float:
        """The mean normalized return over the family's range (trapezoids over the range)."""
        x, y = np.array(self.levels), np.array(self.normalized)
        width = float(x.max() - x.min())
        if width == 0:
            return float(y.mean())
        return float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)) / width)


def curve(record: dict[str, Any], family: str) -> Curve | None:
    """The walker's curve in `family` from its stress result; None where the family was not run or
    its nominal return is not positive."""
    entry = record["families"].get(family)
    if entry is None or any(level["normalized_return"] is None for level in entry["levels"]):
        return None
    points = [(float(entry["nominal_level"]), 1.0, float(record["nominal"]["fall_rate"]))]
    points += [(float(v["level"]), float(v["normalized_return"]), float(v["fall_rate"])) for v in entry["levels"]]
    points.sort()
    return Curve(*(tuple(p[i] for p in points) for i in range(3)))


@dataclass
class StressData:
    """The study's stress results: each run's and each scenario's gait."""

    runs: dict[Key, dict[str, Any]] = field(default_factory=dict)
    gaits: dict[str, dict[str, Any]] = field(default_factory=dict)
    code: dict[Key, Provenance] = field(default_factory=dict)
    """The code that computed each result; the gaits' under ('open-loop', scenario, 0)."""

    def families(self) -> list[str]:
        """The families some run was stressed in, in FAMILIES' order."""
        seen = {name for record in self.runs.values() for name in record["families"]}
        return [f.name for f in FAMILIES if f.name in seen]

    def areas(self, algo: str, scenario: str, families: Sequence[str]) -> list[tuple[int, float]]:
        """(seed, mean robustness over `families`) of each run of `algo` in `scenario` that has them all."""
        out = []
        for (a, sc, seed), record in sorted(self.runs.items()):
            curves = [curve(record, name) for name in families]
            if (a, sc) == (algo, scenario) and curves and all(c is not None for c in curves):
                out.append((seed, float(np.mean([c.area for c in curves if c is not None]))))
        return out

    def gait_area(self, scenario: str, families: Sequence[str]) -> float:
        record = self.gaits.get(scenario)
        curves = [curve(record, name) for name in families] if record is not None else []
        return float(np.mean([c.area for c in curves if c is not None])) if curves and all(curves) else math.nan


def _checked(path: Path, key: str) -> dict[str, Any]:
    record = read_json(path, keys=(key,), what="a stress result of `spotbench stress`")[key]
    try:
        float(record["nominal"]["return_mean"]), float(record["nominal"]["fall_rate"])
        for entry in record["families"].values():
            float(entry["nominal_level"])
            for level in entry["levels"]:
                float(level["level"]), float(level["fall_rate"])
                if level["normalized_return"] is not None:
                    float(level["normalized_return"])
    except (KeyError, TypeError, ValueError, AttributeError):
        raise UsageError(f"corrupt file {path}: not a stress result of `spotbench stress`") from None
    return record


def load_stress(data: StudyData) -> StressData:
    """Every stress result of the study's finished runs and its scenarios' gaits."""
    out = StressData()
    for algo, scenario, seed in data.runs:
        path = run_dir(data.path, algo, scenario, seed) / "eval" / RESULT_FILE
        if path.is_file():
            out.runs[(algo, scenario, seed)] = _checked(path, "policy")
            out.code[(algo, scenario, seed)] = provenance_of(out.runs[(algo, scenario, seed)], path)
    for scenario in data.scenarios:
        path = open_loop_dir(data.path, scenario) / "eval" / RESULT_FILE
        if path.is_file():
            out.gaits[scenario] = _checked(path, "open_loop")
            out.code[("open-loop", scenario, 0)] = provenance_of(out.gaits[scenario], path)
    return out


def _stressed_scenarios(stress: StressData) -> list[str]:
    """Every scenario with a stressed run, in the paper's order (which is the alphabet's)."""
    return sorted({sc for _, sc, _ in stress.runs})


def _scenarios(stress: StressData) -> list[str]:
    """The scenarios the section and its claims pool over: those where every stressed algorithm has
    MIN_SEEDS_FOR_VERDICT stressed runs, when any has (a stress run still under way is judged where
    its cells are full, not on a mixture where one algorithm's runs are missing); else all."""
    algos = {a for a, _, _ in stress.runs}

    def full(scenario: str) -> bool:
        return all(
            sum(1 for a, sc, _ in stress.runs if (a, sc) == (algo, scenario)) >= MIN_SEEDS_FOR_VERDICT for algo in algos
        )

    complete = [sc for sc in _stressed_scenarios(stress) if full(sc)]
    return complete or _stressed_scenarios(stress)


def _at_level(stress: StressData, algo: str, scenario: str, family: str, metric: str) -> list[tuple[float, Estimate]]:
    """Per level of the family (the nominal included): the IQM over runs of `metric` ('normalized'
    or 'falls') with its CI."""
    curves = [
        c
        for (a, sc, _), record in sorted(stress.runs.items())
        if (a, sc) == (algo, scenario) and (c := curve(record, family)) is not None
    ]
    if not curves:
        return []
    levels = curves[0].levels
    return [
        (x, estimate([[getattr(c, metric)[i] for c in curves if c.levels == levels]])) for i, x in enumerate(levels)
    ]


def family_figure(stress: StressData, algos: Sequence[str], family: str, path: Path, caption: str) -> Path:
    """One family's robustness curves, rliable's sample-efficiency style: per scenario, the IQM over
    seeds of the normalized return (top) and of the fall rate (bottom) at each level, with its 95 %
    band, per algorithm, and the open-loop gait dashed."""
    scenarios = _scenarios(stress)
    fig, axes = plt.subplots(2, len(scenarios), figsize=(4.6 * len(scenarios), 6.4), squeeze=False)
    for col, scenario in enumerate(scenarios):
        for row, (metric, label) in enumerate((("normalized", "return / nominal return"), ("falls", "fall rate"))):
            ax = axes[row, col]
            for algo in algos:
                points = _at_level(stress, algo, scenario, family, metric)
                if not points:
                    continue
                x = [p[0] for p in points]
                ax.plot(x, _finite([p[1].value for p in points]), "o-", color=COLORS[algo], lw=2, label=algo.upper())
                low, high = _finite([p[1].low for p in points]), _finite([p[1].high for p in points])
                ax.fill_between(x, low, high, color=COLORS[algo], alpha=0.2)
            gait = stress.gaits.get(scenario)
            gait_curve = curve(gait, family) if gait is not None else None
            if gait_curve is not None:
                ax.plot(
                    gait_curve.levels,
                    getattr(gait_curve, metric),
                    "s--",
                    color=COLORS[OPEN_LOOP],
                    lw=1,
                    label="open-loop gait",
                )
            ax.set_xlabel(FAMILY[family].label)
            ax.set_ylabel(f"{label} (IQM over seeds)")
            if row == 0:
                ax.set_title(f"{scenario}: {family.replace('_', ' ')}", fontsize=9)
                ax.axhline(1.0, color="k", lw=0.6, ls=":")
            else:
                ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
            if ax.has_data() and row == 0:
                ax.legend(fontsize=7)
    return _save(fig, path, caption)


def heat_map(stress: StressData, algos: Sequence[str], path: Path, caption: str) -> Path:
    """Robustness (IQM over all runs of each algorithm, every scenario) per family: algorithm x family."""
    families = stress.families()
    names = [*algos, OPEN_LOOP]
    grid = np.full((len(names), len(families)), np.nan)
    scenarios = _scenarios(stress)
    for j, family in enumerate(families):
        for i, algo in enumerate(algos):
            grid[i, j] = estimate([[v for _, v in stress.areas(algo, sc, [family])] for sc in scenarios]).value
        gaits = [stress.gait_area(sc, [family]) for sc in scenarios]
        grid[-1, j] = float(np.nanmean(gaits)) if np.isfinite(gaits).any() else np.nan
    fig, ax = plt.subplots(figsize=(1.0 * len(families) + 2.5, 0.6 * len(names) + 2.0))
    image = ax.imshow(np.clip(grid, 0.0, 1.1), cmap="RdYlGn", vmin=0.0, vmax=1.1, aspect="auto")
    for (i, j), value in np.ndenumerate(grid):
        ax.text(j, i, fmt(value, 2) if np.isfinite(value) else "—", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(families)), [f.replace("_", "\n") for f in families], fontsize=7)
    ax.set_yticks(range(len(names)), ["open-loop gait" if n == OPEN_LOOP else n.upper() for n in names])
    fig.colorbar(image, ax=ax, label="robustness: mean return / nominal over the family's levels")
    return _save(fig, path, caption)


def _tasks(stress: StressData, algo: str, families: Sequence[str]) -> Seeded:
    return [stress.areas(algo, sc, families) for sc in _scenarios(stress)]


def _values(seeded: Seeded) -> list[list[float]]:
    return [[v for _, v in task] for task in seeded]


def group_families(stress: StressData, group: str | None) -> list[str]:
    """The families of a group that were run (all of them for None)."""
    return [name for name in stress.families() if group is None or FAMILY[name].group == group]


@dataclass(frozen=True)
class RobustnessClaim:
    """A robustness conclusion of the paper: `best` is the most robust (sign +1) or the most
    sensitive (sign -1) over `families`, read as `reading` says."""

    text: str
    paper: str
    best: str
    families: tuple[str, ...]
    reading: str
    sign: float = 1.0


_SENSING = tuple(f.name for f in FAMILIES if f.group == "sensing")
ROBUSTNESS_CLAIMS = (
    RobustnessClaim(
        "SAC is the most robust to sensing noise",
        "robustness to sensing noise (Conclusion)",
        "sac",
        _SENSING,
        "the sensing families",
    ),
    RobustnessClaim(
        "SAC is the most robust to terrain variation",
        "robustness to terrain variation (Conclusion)",
        "sac",
        ("rough_ground",),
        "rougher ground; rough ground itself for flat-trained policies",
    ),
    RobustnessClaim(
        "PPO is the most sensitive to noise and randomization",
        "PPO underperforms: sensitive to noise and domain randomization (Discussion)",
        "ppo",
        (*_SENSING, "battery", "payload", "friction"),
        "the sensing families and the randomized parameters past their ranges (battery, payload, friction)",
        -1.0,
    ),
    RobustnessClaim(
        "SAC is the most practical for deployment",
        "SAC the most practical solution (Conclusion)",
        "sac",
        tuple(f.name for f in FAMILIES),
        "read as: the most robust over all families",
    ),
)


def robustness_claims(data: StudyData, stress: StressData | None = None) -> list[ClaimRow]:
    """The robustness claims judged, in claims.py's ClaimRow shape; empty without stress results."""
    stress = stress if stress is not None else load_stress(data)
    if not stress.runs:
        return []
    return [_claim_row(data, stress, claim) for claim in ROBUSTNESS_CLAIMS]


def _claim_row(data: StudyData, stress: StressData, claim: RobustnessClaim) -> ClaimRow:
    families = [name for name in claim.families if name in stress.families()]
    text = f"{claim.text} ({claim.reading})"
    waiting = [sc for sc in _stressed_scenarios(stress) if sc not in _scenarios(stress)]
    if waiting:
        text += (
            f" (judged on {', '.join(_scenarios(stress))}; {', '.join(waiting)}: stress results of fewer than "
            f"{MIN_SEEDS_FOR_VERDICT} runs of each algorithm yet)"
        )
    others = [a for a in data.spec.algos if a != claim.best]
    seeded = {a: _tasks(stress, a, families) for a in data.spec.algos} if families else {}
    runs = {a: _values(s) for a, s in seeded.items()}
    if claim.best not in runs or not others or not any(runs[claim.best]):
        return ClaimRow(text, claim.paper, "not in this study", (), "not tested", "")
    scenarios = _scenarios(stress)
    result, probabilities = _judge(runs, claim.best, others, claim.sign, BOOTSTRAP_SAMPLES)
    if claim.sign < 0:  # "most sensitive": P(best better than X) is P(its robustness below X's)
        probabilities = [p.replace(" better than ", " more sensitive than ") for p in probabilities]
    gaits = ", ".join(f"{fmt(stress.gait_area(sc, families))} ({sc})" for sc in scenarios)
    ours = (
        "IQM robustness (mean return / nominal over the families' levels): "
        + ", ".join(f"{a.upper()} {fmt(estimate(r).value)}" for a, r in runs.items())
        + f"; open-loop gait {gaits}"
    )
    reason = different_code(data, [claim.best, *others], scenarios)
    foreign = foreign_evaluations({k: p for k, p in stress.code.items() if k[1] in scenarios}, data)
    if reason is None and foreign:
        reason = f"stress results of {describe(foreign)} computed with another env fingerprint than the runs'"
    if reason is not None and result != "no data":
        result = f"no verdict: not one code ({reason})"
    elif result in ("supported", "contradicted"):
        result += leave_one_out(seeded, claim.best, others, claim.sign, scenarios, result)
    budget = budget_note(data, [claim.best, *others], scenarios)
    return ClaimRow(text, claim.paper, ours, tuple(probabilities), result, budget)


def _improvement_rows(stress: StressData, algos: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    """P(A more robust than B) with its CI, per group of families and over all, for each pair."""
    pairs = [(a, b) for i, a in enumerate(algos) for b in algos[i + 1 :]]
    rows = []
    for group in (*[g for g in GROUPS if group_families(stress, g)], None):
        families = group_families(stress, group)
        cells = [group or "all families"]
        for a, b in pairs:
            x, y = _values(_tasks(stress, a, families)), _values(_tasks(stress, b, families))
            low, high = probability_of_improvement_ci(x, y)
            cells.append(fmt_probability(probability_of_improvement(x, y), low, high))
        rows.append(cells)
    return ["families", *(f"P({a.upper()} more robust than {b.upper()})" for a, b in pairs)], rows


def _area_rows(stress: StressData, algos: Sequence[str]) -> list[list[str]]:
    """Per family: each algorithm's robustness (IQM over runs, every scenario, CI) and the gait's."""
    scenarios = _scenarios(stress)
    rows = []
    for family in stress.families():
        cells = [f"{family.replace('_', ' ')} ({FAMILY[family].group})"]
        cells += [fmt_estimate(estimate(_values(_tasks(stress, a, [family])))) for a in algos]
        cells.append(", ".join(fmt(stress.gait_area(sc, [family])) for sc in scenarios))
        rows.append(cells)
    return rows


HEAT_MAP_FIGURE = "fig_robustness_heatmap.png"
"""The section's algorithm x family heat map, in the report folder (the summary shows it too)."""


def robustness_section(data: StudyData, out: Path) -> list[str]:
    """The section's Markdown, drawing its figures into `out`; nothing when the study has no stress
    results (`spotbench stress STUDY_DIR` makes them)."""
    stress = load_stress(data)
    if not stress.runs:
        return []
    algos = [a for a in data.spec.algos if any(k[0] == a for k in stress.runs)]
    scenarios = _scenarios(stress)
    used = sum(1 for _, sc, _ in stress.runs if sc in scenarios)
    waiting = [sc for sc in _stressed_scenarios(stress) if sc not in scenarios]
    later = f"; {', '.join(waiting)}: too few runs stressed yet, left out" if waiting else ""
    counts = sorted({len(r["seeds"]) for r in stress.runs.values()})
    episodes = str(counts[0]) if len(counts) == 1 else f"{counts[0]} to {counts[-1]}"
    dropped = sorted(k for k, r in stress.runs.items() if not r["nominal"]["return_mean"] > 0)
    lines = [
        "## Robustness beyond training (stress suite)",
        "",
        f"Each run's final policy, and the open-loop gait on the same episodes, under perturbations beyond the "
        f"training randomization (`spotbench stress STUDY_DIR`; {used} runs of {', '.join(scenarios)}{later}), "
        f"each family at its nominal and at increasing levels, {episodes} episodes per level on the stress seeds "
        "(the same at every level; randomized physics as in training). A run's *normalized return* at a level is its "
        "return there over its own nominal return; its *robustness* in a family is the mean normalized return over "
        "the family's range (the area under its curve over the range): 1 when nothing is lost. Each value is the IQM "
        "over runs with its 95 % stratified-bootstrap CI (scenarios the strata).",
        "",
        evaluation_code("Stress results", stress.code, data),
        "",
    ]
    if dropped:
        lines += [f"Left out, their nominal return not positive: {len(dropped)} runs.", ""]
    header = ["family", *(f"{a.upper()} robustness" for a in algos), "open-loop gait"]
    lines += table(header, _area_rows(stress, algos))
    caption = f"spotbench preset {data.spec.preset}: IQM over runs of each algorithm, every scenario"
    heat_map(stress, algos, out / HEAT_MAP_FIGURE, caption)
    lines += [f"![robustness per algorithm and family]({HEAT_MAP_FIGURE})", ""]
    header, rows = _improvement_rows(stress, algos)
    lines += ["Probability that one algorithm's run is more robust than another's (rliable's, 95 % CI):", ""]
    lines += table(header, rows)
    for family in stress.families():
        name = f"fig_robustness_{family}.png"
        caption = f"spotbench preset {data.spec.preset}: IQM over seeds, 95 % band; dashed: the open-loop gait"
        family_figure(stress, algos, family, out / name, caption)
        lines += [f"![{family.replace('_', ' ')}: robustness curves]({name})", ""]
    return lines


@dataclass(frozen=True)
class OwnerView:
    """What a robot owner needs to choose an export: its worst family and the largest push it takes."""

    worst_family: str
    worst: float
    """Its robustness in that family (mean return / nominal over the family's levels)."""
    largest_push: float | None
    """The largest push (N·s) under which it fell in none of its episodes; 0 when it fell at every
    level; None when it was not pushed."""
    recommended: bool = False
    """The export of its scenario whose worst family is the least bad."""


def owner_view(stress: StressData) -> dict[Key, OwnerView]:
    """Per stressed run: its OwnerView, the recommended one of each scenario marked."""
    views: dict[Key, OwnerView] = {}
    for key, record in stress.runs.items():
        areas = {name: c.area for name in record["families"] if (c := curve(record, name)) is not None}
        if not areas:
            continue
        worst = min(areas, key=areas.__getitem__)
        pushes = record["families"].get("pushes")
        largest = None
        if pushes is not None:
            held = [float(v["level"]) for v in pushes["levels"] if v["fall_rate"] == 0]
            largest = max(held, default=0.0)
        views[key] = OwnerView(worst, areas[worst], largest)
    for scenario in {k[1] for k in views}:
        best = max((k for k in views if k[1] == scenario), key=lambda k: (views[k].worst, -k[2]))
        views[best] = OwnerView(views[best].worst_family, views[best].worst, views[best].largest_push, True)
    return views


OWNER_HEADER = ["worst family (robustness)", "largest push survived"]
"""The columns owner_cells gives, for the Pretrained policies table."""


def owner_cells(view: OwnerView | None) -> list[str]:
    """OWNER_HEADER's cells for one export ('not stressed' without a result)."""
    if view is None:
        return ["not stressed", "—"]
    mark = " **(recommended)**" if view.recommended else ""
    push = "not pushed" if view.largest_push is None else f"{view.largest_push:g} N·s"
    return [f"{view.worst_family.replace('_', ' ')} {fmt(view.worst, 2)}{mark}", push]
