"""`spotbench report STUDY_DIR`: figures and report.md, our results beside the paper's."""

from __future__ import annotations

import os
import platform
from collections.abc import Callable
from pathlib import Path

import numpy as np

from spotbench.report import figures
from spotbench.report.data import StudyData, cross_condition, load_study, own_condition
from spotbench.report.stats import iqm, probability_of_improvement, probability_of_improvement_ci, stratified_bootstrap_ci
from spotbench.train.rundir import atomic_write_text

MIN_SEEDS_FOR_VERDICT = 3
"""Below this many seeds per cell a bootstrap over seeds cannot bound anything honestly (with two
runs every resample is one of three), so no claim is called supported or contradicted."""

TABLE_METRICS = (
    ("return_mean", "return", False),
    ("mean_forward_velocity", "speed m/s", False),
    ("slip", "slip m/s", True),
    ("fall_rate", "fall rate", True),
    ("energy", "Σu²/step", True),
    ("mech_energy", "mech. energy J", True),
    ("cost_of_transport", "CoT", True),
    ("smoothness", "Σq̈²/step", True),
    ("posture", "|roll|+|pitch| rad", True),
)


def _fmt(value: float) -> str:
    if not np.isfinite(value):
        return "n/a"
    return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.3e}"


def _cell(scores: list[float]) -> str:
    if not scores:
        return "—"
    low, high = stratified_bootstrap_ci([scores])
    return f"{_fmt(iqm(scores))} [{_fmt(low)}, {_fmt(high)}]"


def _provenance(data: StudyData) -> str:
    spec = data.spec
    overrides = "; ".join(f"{a}: {o}" for a, o in spec["hyperparams"].items() if o) or "none"
    return (
        f"preset `{spec['preset']}`: {spec['steps']:,} env steps per run, {spec['seeds']} seeds, "
        f"scenarios {', '.join(data.scenarios)}, {spec['horizon']}-step episodes, "
        f"{spec['final_episodes']} evaluation episodes per condition; hyperparameters of Table 1 (with spotbench/train/hyperparams.py's stated deviations), overridden: {overrides}"
    )


def _tasks(data: StudyData, algo: str, metric: str, scenarios: list[str], sign: float, condition: Callable[[str], str] = own_condition) -> list[list[float]]:
    return [[sign * v for v in data.scores(algo, sc, condition(sc), metric)] for sc in scenarios]


def _poi_text(data: StudyData, a: str, b: str, metric: str, scenarios: list[str], lower_better: bool, condition: Callable[[str], str] = own_condition) -> tuple[float, float, float]:
    sign = -1.0 if lower_better else 1.0
    x, y = _tasks(data, a, metric, scenarios, sign, condition), _tasks(data, b, metric, scenarios, sign, condition)
    return probability_of_improvement(x, y), *probability_of_improvement_ci(x, y)


def _claim(data: StudyData, best: str, metric: str, scenarios: list[str], lower_better: bool, condition: Callable[[str], str] = own_condition) -> tuple[str, str]:
    """Our numbers for a claim that `best` is best on `metric`, and a verdict from P(best > other)."""
    algos = [a for a in data.spec["algos"] if a != best]
    scenarios = [s for s in scenarios if s in data.scenarios]
    if best not in data.spec["algos"] or not algos or not scenarios:
        return "not in this study", "not tested"
    ours = ", ".join(f"{a.upper()} {_fmt(iqm(sum(_tasks(data, a, metric, scenarios, 1.0, condition), [])))}" for a in data.spec["algos"])
    verdicts = []
    for other in algos:
        p, low, high = _poi_text(data, best, other, metric, scenarios, lower_better, condition)
        ours += f"; P({best.upper()} better than {other.upper()}) = {p:.2f} [{low:.2f}, {high:.2f}]"
        verdicts.append("yes" if low > 0.5 else ("no" if high < 0.5 else "open"))
    direction = "same direction as the paper" if all(v == "yes" for v in verdicts) else ("opposite direction" if any(v == "no" for v in verdicts) else "mixed")
    if data.spec["seeds"] < MIN_SEEDS_FOR_VERDICT:
        verdict = f"not resolved: {data.spec['seeds']} seeds (our data point the {direction})" if direction != "mixed" else f"not resolved: {data.spec['seeds']} seeds"
    elif all(v == "yes" for v in verdicts):
        verdict = "supported"
    elif any(v == "no" for v in verdicts):
        verdict = "contradicted"
    else:
        verdict = "not resolved at this budget and seed count"
    return ours, verdict


def _curve_auc(data: StudyData, algo: str, scenario: str) -> list[float]:
    """Mean evaluation return over the learning curve (a convergence-speed score)."""
    out = []
    for seed in range(data.spec["seeds"]):
        run = data.runs.get((algo, scenario, seed))
        if run and run.curve:
            out.append(float(np.mean([r["return_mean"] for r in run.curve])))
    return out


def write_report(study_dir: Path) -> Path:
    data = load_study(study_dir)
    out = Path(study_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    prov = _provenance(data)
    figures.learning_curves(data, out / "fig2_learning_curves.png", prov)
    figures.slip_and_falls(data, out / "fig3_slip_fall.png", prov)
    figures.energy_and_smoothness(data, out / "fig4_energy_smoothness.png", prov)
    figures.terrain_performance(data, out / "fig5_terrain.png", prov)
    lines = [f"# spotbench study report: `{data.spec['preset']}`", ""]
    lines += ["## Set-up", "", f"- {prov}."]
    if data.wall_s is not None:
        lines.append(f"- Wall time of the study: {data.wall_s / 60:.1f} min on {os.cpu_count()} cores ({platform.machine()}, {platform.system()}, Python {platform.python_version()}).")
    lines.append("- Every number below is the interquartile mean (IQM) over seeds with a 95 % stratified-bootstrap confidence interval in brackets; each seed's value is its mean over the evaluation episodes (deterministic policy, fixed evaluation seeds shared by all algorithms). The open-loop gait (zero action) is evaluated on the same seeds.")
    if data.spec["seeds"] < 5:
        lines.append(f"- With {data.spec['seeds']} seeds per cell the bootstrap intervals understate the uncertainty (rliable's authors ask for at least 5 runs): read them as the spread of what was observed.")
    if data.missing:
        lines.append(f"- Missing (not finished) runs, left out: {', '.join(data.missing)}.")
    lines += ["", "## Learning curves (paper Figure 2)", "", "![learning curves](fig2_learning_curves.png)", "", f"*{prov}.*", ""]

    lines += ["## Final performance in the training scenario (randomized physics)", ""]
    for sc in data.scenarios:
        cond = own_condition(sc)
        lines += [f"### {sc}", "", "| policy | " + " | ".join(t for _, t, _ in TABLE_METRICS) + " |", "|---" * (len(TABLE_METRICS) + 1) + "|"]
        for algo in data.spec["algos"]:
            lines.append(f"| {algo.upper()} | " + " | ".join(_cell(data.scores(algo, sc, cond, m)) for m, _, _ in TABLE_METRICS) + " |")
        ol = data.open_loop.get(sc, {}).get(cond, {})
        lines.append("| open-loop gait | " + " | ".join(_fmt(ol.get(m, np.nan)) for m, _, _ in TABLE_METRICS) + " |")
        lines += ["", f"*{prov}.*", ""]

    lines += ["## Probability of improvement (return, all scenarios, stratified)", "", "| P(row > column) | " + " | ".join(a.upper() for a in data.spec["algos"]) + " |", "|---" * (len(data.spec["algos"]) + 1) + "|"]
    for a in data.spec["algos"]:
        cells = []
        for b in data.spec["algos"]:
            if a == b:
                cells.append("—")
            else:
                p, low, high = _poi_text(data, a, b, "return_mean", data.scenarios, False)
                cells.append(f"{p:.2f} [{low:.2f}, {high:.2f}]")
        lines.append(f"| {a.upper()} | " + " | ".join(cells) + " |")
    lines += ["", f"*{prov}.*", ""]

    lines += ["## Stability: foot slip and falls (paper Figure 3)", "", "![slip and falls](fig3_slip_fall.png)", "", f"*{prov}.*", ""]
    lines += ["## Energy and smoothness (paper Figure 4)", "", "Normalized per scenario to the open-loop gait = 1 (top) and to ARS = 1 as the paper did (bottom). The paper's energy, Σu², is 0 for the open-loop gait, so only the ARS normalization exists for it; mechanical energy is what the battery pays.", "", "![energy and smoothness](fig4_energy_smoothness.png)", ""]
    lines += ["| metric | normalization | " + " | ".join(a.upper() for a in data.spec["algos"]) + " |", "|---|---|" + "---|" * len(data.spec["algos"])]
    for metric, title in figures.ENERGY_METRICS:
        for reference in ("open-loop", "ars"):
            values = figures.normalized(data, metric, reference) if (reference == "open-loop" or "ars" in data.spec["algos"]) else {}
            lines.append(f"| {title} | {reference} = 1 | " + " | ".join((f"{_fmt(values[a][0])} [{_fmt(values[a][1])}, {_fmt(values[a][2])}]" if a in values else "n/a") for a in data.spec["algos"]) + " |")
    lines += ["", f"*{prov}.*", ""]
    lines += ["## Terrain and sensing (paper Figure 5)", "", "Each policy in its training scenario (randomized and nominal physics) and on the other terrain.", "", "![terrain performance](fig5_terrain.png)", "", f"*{prov}.*", ""]

    flat = [s for s in data.scenarios if s == "flat-contact"]
    rough = [s for s in data.scenarios if s.startswith("rough")]
    # Without rough-terrain training, the rough claim is tested on flat-trained policies on rough.
    rough_condition, rough_note = (own_condition, "") if rough else (cross_condition, " (ours: flat-trained policies evaluated on rough terrain)")
    rough = rough or data.scenarios
    claims = [
        ("ARS reaches the highest final return on flat terrain with contact sensing", "ARS 17.4, SAC 10.2, PPO 7.2", "ars", "return_mean", flat, False),
        ("SAC has the lowest foot slip in all scenarios", "SAC lowest (Fig. 3a)", "sac", "slip", data.scenarios, True),
        ("SAC has the lowest fall rate in all scenarios", "SAC lowest (Fig. 3b)", "sac", "fall_rate", data.scenarios, True),
        ("ARS uses the least energy (normalized to ARS = 1)", "ARS 1.0, SAC 1.5, PPO 2.5", "ars", "energy", data.scenarios, True),
        ("SAC moves its joints most smoothly", "SAC 0.8, ARS 1.2, PPO 2.2", "sac", "smoothness", data.scenarios, True),
    ]
    lines += ["## The paper's claims beside ours", "", f"Verdict from the probability of improvement: *supported* when the claimed algorithm beats every other with a CI above 0.5, *contradicted* when one beats it with a CI below 0.5, otherwise not resolved; with fewer than {MIN_SEEDS_FOR_VERDICT} seeds no verdict is given, only the direction of our data. Returns are on different scales (the paper gives no reward weights), so orderings are compared, not raw values.", "", "| claim (paper) | paper's numbers | ours | verdict |", "|---|---|---|---|"]
    for text, paper, best, metric, scs, lower in claims:
        ours, verdict = _claim(data, best, metric, scs, lower)
        lines.append(f"| {text} | {paper} | {ours} | {verdict} |")
    ours, verdict = _claim(data, "sac", "return_mean", rough, False, rough_condition)
    lines.append(f"| SAC performs best on rough terrain{rough_note} | SAC highest (Fig. 5) | {ours} | {verdict} |")
    conv = [(a, sum((_curve_auc(data, a, s) for s in data.scenarios), [])) for a in data.spec["algos"]]
    conv_text = ", ".join(f"{a.upper()} {_fmt(iqm(v))}" for a, v in conv)
    lines.append(f"| ARS converges fastest | ARS fastest in all panels of Fig. 2 | mean evaluation return over the curve: {conv_text} | {'consistent' if conv and max(conv, key=lambda t: iqm(t[1]))[0] == 'ars' else 'not consistent'} (descriptive) |")
    lines += ["", f"*{prov}.*", ""]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    return out / "report.md"
