"""The report's sim-to-sim section: each algorithm's transfer gap between the two engines, from
`spotbench sim2sim STUDY_DIR`'s RUN/eval/sim2sim.json, beside the open-loop gait's own gap.

Its own module, as robustness.py and sensing.py are, so that build.py only orders the sections.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

from spotbench.report import figures
from spotbench.report.aggregate import Estimate, estimate
from spotbench.report.data import StudyData
from spotbench.report.markdown import fmt, fmt_estimate
from spotbench.report.markdown import table as _table
from spotbench.report.provenance import evaluation_code


def _percent(value: float | None) -> float:
    """A relative gap in per cent; NaN (no data) where there is none (the own engine's value was 0)."""
    return float("nan") if value is None else 100.0 * value


def _policy_gap(runs: list[dict], metric: str, key: str) -> Estimate:
    """IQM and CI over runs of one entry ('own', 'other', or 'relative', in per cent) of a metric's gap."""
    values = [r["gap"]["policy"][metric][key] for r in runs]
    return estimate([[_percent(v) if key == "relative" else float(v) for v in values]])


def transfer_section(data: StudyData, out: Path) -> list[str]:
    """Each algorithm's transfer gap, from `spotbench sim2sim STUDY_DIR`'s RUN/eval/sim2sim.json;
    nothing when no run has one."""
    results = {key: run.sim2sim for key, run in sorted(data.runs.items()) if run.sim2sim is not None}
    if not results:
        return []
    first = next(iter(results.values()))
    own, other = first["trained_in"], first["transferred_to"]
    counts = sorted({len(r["seeds"]) for r in results.values()})
    episodes = str(counts[0]) if len(counts) == 1 else f"{counts[0]} to {counts[-1]}"
    lines = [
        "## Transfer to another engine (sim-to-sim)",
        "",
        f"Each run's final policy in {own}, the engine it trained in, and in {other}, on the same {episodes} seeds "
        "(randomized physics: one seed draws the same ground, masses, frictions, voltage and noise in both; its "
        "training terrain; `spotbench sim2sim STUDY_DIR`), and the open-loop gait on those seeds, which shows the "
        f"engines' own gap. Gap: {other} minus {own}, relative to {own}'s value, in per cent (IQM over runs, 95 % "
        "CI). A policy *beats the gait* in an engine when its return there is above the open-loop gait's, paired on "
        f"the seeds, by more than twice the standard error of the difference; it *survives* the change of engine "
        f"when it beats the gait in {own} and still does in {other}.",
        "",
        evaluation_code(
            "Sim-to-sim results",
            {key: run.sim2sim_provenance for key, run in data.runs.items() if run.sim2sim is not None},
            data,
        ),
        "",
    ]
    rows, verdicts = [], []
    for sc in data.scenarios:
        for algo in data.spec.algos:
            runs = [results[(algo, sc, k)] for k in range(data.spec.seeds) if (algo, sc, k) in results]
            if not runs:
                continue
            gap = partial(_policy_gap, runs)
            beat = [r for r in runs if r["beats_open_loop"][own]["learned"]]
            survived = [r for r in beat if r["beats_open_loop"][other]["learned"]]
            rows.append(
                [
                    algo.upper(),
                    sc,
                    str(len(runs)),
                    fmt_estimate(gap("return_mean", "own")),
                    fmt_estimate(gap("return_mean", "other")),
                    fmt_estimate(gap("return_mean", "relative")),
                    fmt_estimate(gap("mean_forward_velocity", "relative")),
                    f"{fmt(gap('fall_rate', 'own').value)} → {fmt(gap('fall_rate', 'other').value)}",
                    f"{len(beat)} of {len(runs)}",
                    f"{len(survived)} of {len(beat)}" if beat else "none to carry",
                ]
            )
            carried = (
                f"; {len(survived)} of those {len(beat)} still do in {other}." if beat else ": none to carry over."
            )
            verdicts.append(
                f"- {algo.upper()} in {sc}: {len(beat)} of {len(runs)} runs beat the open-loop gait in {own}{carried}"
            )
        reference = next((r for (_, s, _), r in results.items() if s == sc), None)
        if reference is not None:
            g = reference["gap"]["open_loop"]
            rows.append(
                [
                    "open-loop gait",
                    sc,
                    "—",
                    fmt(g["return_mean"]["own"]),
                    fmt(g["return_mean"]["other"]),
                    fmt(_percent(g["return_mean"]["relative"])),
                    fmt(_percent(g["mean_forward_velocity"]["relative"])),
                    f"{fmt(g['fall_rate']['own'])} → {fmt(g['fall_rate']['other'])}",
                    "—",
                    "—",
                ]
            )
    header = [
        "policy",
        "scenario",
        "runs",
        f"return in {own}",
        f"return in {other}",
        "return gap (%)",
        "speed gap (%)",
        f"fall rate, {own} → {other}",
        f"beat the gait in {own}",
        f"survive in {other}",
    ]
    drawn = [sc for sc in data.scenarios if any(key[1] == sc for key in results)]
    caption = f"spotbench preset {data.spec.preset}: one dot per run, its final policy on the sim2sim seeds"
    figures.transfer(results, drawn, (own, other), out / "fig_transfer.png", caption)
    figure = ["", "![sim-to-sim per run](fig_transfer.png)", ""]
    return lines + _table(header, rows) + verdicts + figure
