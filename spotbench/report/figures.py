"""The report's figures (PNG), one function per figure of the paper. Every bar and curve is the
IQM over seeds with its 95 % stratified-bootstrap interval; a cell without data draws nothing
(the report's text says which)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spotbench.fileio import atomic_path  # noqa: E402
from spotbench.report.aggregate import OPEN_LOOP, Estimate, estimate, normalized  # noqa: E402
from spotbench.report.data import StudyData, cross_condition, own_condition  # noqa: E402
from spotbench.report.stats import iqm, iqm_ci  # noqa: E402
from spotbench.scenarios import other_terrain, parse_scenario  # noqa: E402

COLORS = {"ars": "#1f77b4", "sac": "#2ca02c", "ppo": "#d62728", OPEN_LOOP: "#7f7f7f"}
ENERGY_METRICS = (
    ("energy", "energy, paper's mean Σu² per step"),
    ("mech_energy", "mechanical energy Σ|τ·q̇|·dt (J)"),
    ("smoothness", "smoothness, mean Σq̈² per step"),
)


def _save(fig: plt.Figure, path: Path, caption: str) -> Path:
    fig.text(0.5, 0.005, caption, ha="center", va="bottom", fontsize=7, color="#444444", wrap=True)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path


def _finite(values: list[float]) -> np.ndarray:
    """Heights and error bars matplotlib can draw: non-finite values become NaN (not drawn)."""
    x = np.asarray(values, dtype=float)
    return np.where(np.isfinite(x), x, np.nan)


def learning_curves(data: StudyData, path: Path, caption: str, marks: Sequence[int] = ()) -> Path:
    """Figure 2: IQM over seeds of the evaluation return, 95 % bootstrap band and each seed's own
    curve (thin), per scenario; a dotted vertical line at each of `marks` (a study's milestones)."""
    scenarios = data.scenarios
    cols = min(2, len(scenarios))
    rows = int(np.ceil(len(scenarios) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows), squeeze=False)
    for ax, scenario in zip(axes.flat, scenarios):
        for algo in data.spec.algos:
            curves = [run.curve for (a, sc, _), run in sorted(data.runs.items()) if (a, sc) == (algo, scenario)]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            steps = np.mean([[r["env_steps"] for r in c[:n]] for c in curves], axis=0)
            returns = np.array([[r["return_mean"] for r in c[:n]] for c in curves])
            band = _finite([v for i in range(n) for v in iqm_ci([returns[:, i]])]).reshape(n, 2)
            ax.plot(
                steps,
                _finite([iqm(returns[:, i]) for i in range(n)]),
                color=COLORS[algo],
                lw=2,
                label=f"{algo.upper()} (IQM of {len(curves)} seeds)",
            )
            ax.fill_between(steps, band[:, 0], band[:, 1], color=COLORS[algo], alpha=0.2)
            for c in curves:  # each seed's whole curve, so a single outlying seed shows
                ax.plot(
                    [r["env_steps"] for r in c],
                    _finite([r["return_mean"] for r in c]),
                    color=COLORS[algo],
                    lw=0.7,
                    alpha=0.45,
                )
        baseline = data.curve_baseline(scenario)
        if math.isfinite(baseline):
            ax.axhline(baseline, color=COLORS[OPEN_LOOP], ls="--", lw=1, label="open-loop gait")
        for k, steps in enumerate(marks):
            ax.axvline(steps, color="k", ls=":", lw=0.8, label="milestones" if k == 0 else None)
        ax.set_title(scenario)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("evaluation return (IQM)")
        ax.grid(alpha=0.3)
        if ax.has_data():
            ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(scenarios) :]:
        ax.axis("off")
    return _save(fig, path, caption)


def _heights(row: list[Estimate]) -> tuple[np.ndarray, np.ndarray]:
    """Bar heights and (lower, upper) error lengths; what is not finite is not drawn."""
    centre = _finite([e.value for e in row])
    err = np.array([centre - _finite([e.low for e in row]), _finite([e.high for e in row]) - centre])
    return centre, np.nan_to_num(err)


def _bars(ax: plt.Axes, names: list[str], estimates: list[list[Estimate]], labels: list[str]) -> None:
    """Grouped bars: estimates[k][g] is name k's estimate in group g."""
    width = 0.8 / len(names)
    for k, (name, row) in enumerate(zip(names, estimates)):
        x = np.arange(len(labels)) + (k - (len(names) - 1) / 2) * width
        centre, err = _heights(row)
        label = "open-loop gait" if name == OPEN_LOOP else name.upper()
        ax.bar(x, centre, width, color=COLORS[name], label=label, yerr=err, capsize=2)
    ax.set_xticks(np.arange(len(labels)), labels, fontsize=8)
    ax.grid(axis="y", alpha=0.3)


def _grouped_bars(ax: plt.Axes, data: StudyData, groups: list[tuple[str, str, str]], metric: str) -> None:
    """Bars per algorithm and the open-loop gait for each (label, scenario, condition)."""
    rows = [[estimate([data.scores(algo, sc, cond, metric)]) for _, sc, cond in groups] for algo in data.spec.algos]
    open_loop = [data.open_loop_score(sc, cond, metric) for _, sc, cond in groups]
    rows.append([Estimate(v, v, v) for v in open_loop])
    _bars(ax, [*data.spec.algos, OPEN_LOOP], rows, [g[0] for g in groups])


def slip_and_falls(data: StudyData, path: Path, caption: str) -> Path:
    """Figure 3: foot slip (a) and fall rate (b) per algorithm and scenario."""
    groups = [(sc, sc, own_condition(sc)) for sc in data.scenarios]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    _grouped_bars(axes[0], data, groups, "slip")
    axes[0].set_title("(a) foot slip: stance-foot horizontal speed (m/s)")
    _grouped_bars(axes[1], data, groups, "fall_rate")
    axes[1].set_title("(b) fall rate (fraction of episodes)")
    axes[1].set_ylim(0, 1.05)
    axes[0].legend(fontsize=8)
    return _save(fig, path, caption)


def energy_and_smoothness(data: StudyData, path: Path, caption: str) -> Path:
    """Figure 4: energy and smoothness, normalised to the open-loop gait = 1 and to ARS = 1."""
    references = [OPEN_LOOP] + (["ars"] if "ars" in data.spec.algos else [])
    fig, axes = plt.subplots(len(references), len(ENERGY_METRICS), figsize=(12, 3.3 * len(references)), squeeze=False)
    for r, reference in enumerate(references):
        for m, (metric, title) in enumerate(ENERGY_METRICS):
            ax = axes[r, m]
            ax.set_title(f"{title}\n(normalised: {reference} = 1)", fontsize=9)
            values = {a: e for a, e in normalized(data, metric, reference).items() if e.has_data}
            if not values:
                ax.text(
                    0.5,
                    0.5,
                    f"not defined: no positive {reference} value",
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                    fontsize=9,
                )
                ax.set_axis_off()
                continue
            centre, err = _heights(list(values.values()))
            ax.bar([a.upper() for a in values], centre, color=[COLORS[a] for a in values], yerr=err, capsize=3)
            ax.grid(axis="y", alpha=0.3)
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
    return _save(fig, path, caption)


def terrain_performance(data: StudyData, path: Path, caption: str) -> Path:
    """Figure 5: return per training scenario in its own terrain (randomised and nominal) and on
    the other terrain."""
    groups = []
    for sc in data.scenarios:
        other = other_terrain(parse_scenario(sc)[0])
        groups += [
            (f"{sc}\nrandomized", sc, own_condition(sc)),
            (f"{sc}\nnominal", sc, own_condition(sc, False)),
            (f"{sc}\n-> {other}", sc, cross_condition(sc)),
        ]
    fig, ax = plt.subplots(figsize=(max(7, 1.6 * len(groups)), 4))
    _grouped_bars(ax, data, groups, "return_mean")
    ax.set_ylabel("evaluation return (IQM over seeds)")
    ax.set_title("performance per terrain and sensing (trained scenario -> evaluation condition)")
    ax.legend(fontsize=8)
    return _save(fig, path, caption)


def seed_returns(data: StudyData, path: Path, caption: str) -> Path:
    """Each run's final return in its training scenario (randomized physics), one dot per seed
    labelled with its seed, the IQM as a bar and the open-loop gait as a dashed line."""
    scenarios = data.scenarios
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.6 * len(scenarios), 3.8), squeeze=False)
    for ax, sc in zip(axes.flat, scenarios):
        cond = own_condition(sc)
        for x, algo in enumerate(data.spec.algos):
            scored = data.seed_scores(algo, sc, cond, "return_mean")
            values = [v for _, v in scored]
            if not values:
                continue
            ax.bar(x, _finite([iqm(values)])[0], 0.6, color=COLORS[algo], alpha=0.35)
            offsets = np.linspace(-0.18, 0.18, len(values)) if len(values) > 1 else [0.0]
            ax.scatter(x + np.asarray(offsets), _finite(values), color=COLORS[algo], s=18, zorder=3)
            for dx, (seed, v) in zip(offsets, scored):
                if np.isfinite(v):
                    ax.annotate(str(seed), (x + dx, v), fontsize=6, ha="center", va="bottom")
        gait = data.open_loop_score(sc, cond, "return_mean")
        if np.isfinite(gait):
            ax.axhline(gait, color=COLORS[OPEN_LOOP], ls="--", lw=1, label="open-loop gait")
            ax.legend(fontsize=8)
        ax.set_xticks(range(len(data.spec.algos)), [a.upper() for a in data.spec.algos])
        ax.set_title(f"{sc}: final return per seed", fontsize=9)
        ax.set_ylabel("evaluation return")
        ax.grid(axis="y", alpha=0.3)
    return _save(fig, path, caption)


def transfer(
    results: dict[tuple[str, str, int], dict], scenarios: list[str], engines: tuple[str, str], path: Path, caption: str
) -> Path:
    """Sim-to-sim: each run's return in the engine it trained in (x) against the other engine (y),
    one dot per seed labelled with its seed, per training scenario that has results; the open-loop
    gait as a grey square, its return in the other engine as a dotted line (a policy well below it
    does not survive the change), and y = x, where nothing is lost."""
    own, other = engines
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.6 * len(scenarios), 4.2), squeeze=False)
    for ax, sc in zip(axes.flat, scenarios):
        cell = {key: r for key, r in results.items() if key[1] == sc}
        points = []
        for (algo, _, seed), r in sorted(cell.items()):
            ret = r["gap"]["policy"]["return_mean"]
            points.append((ret["own"], ret["other"]))
            ax.scatter(ret["own"], ret["other"], color=COLORS[algo], s=22, zorder=3, label=algo.upper())
            ax.annotate(str(seed), (ret["own"], ret["other"]), fontsize=6, ha="left", va="bottom")
        gait = next(iter(cell.values()))["gap"]["open_loop"]["return_mean"]
        points.append((gait["own"], gait["other"]))
        ax.scatter(
            gait["own"], gait["other"], color=COLORS[OPEN_LOOP], marker="s", s=26, zorder=3, label="open-loop gait"
        )
        ax.axhline(gait["other"], color=COLORS[OPEN_LOOP], ls=":", lw=1)
        low, high = float(np.min(points)), float(np.max(points))
        pad = 0.05 * (high - low or 1.0)
        ax.plot([low - pad, high + pad], [low - pad, high + pad], color="#999999", ls="--", lw=0.8)
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles))
        ax.legend(unique.values(), unique.keys(), fontsize=7)
        ax.set_xlabel(f"return in {own} (trained here)")
        ax.set_ylabel(f"return in {other}")
        ax.set_title(f"{sc}: sim-to-sim per run", fontsize=9)
        ax.grid(alpha=0.3)
    return _save(fig, path, caption)


Band = tuple[float, float, float]
"""A value and its 95 % CI."""


def improvement_by_budget(
    panels: dict[str, dict[str, dict[int, Band]]], reference: str, path: Path, caption: str
) -> Path:
    """P(X better than `reference`) against the budget (env steps per run), one panel per entry of
    `panels` (its title -> per algorithm X -> per budget, the probability and its CI band), with
    0.5 (no difference) dotted; a budget without data draws nothing."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.8), squeeze=False)
    for ax, (title, series) in zip(axes.flat, panels.items()):
        for algo, points in series.items():
            steps = sorted(points)
            p, low, high = (_finite([points[s][i] for s in steps]) for i in range(3))
            color = COLORS.get(algo, "#9467bd")
            ax.plot(steps, p, color=color, marker="o", lw=2, label=f"P({algo.upper()} better than {reference.upper()})")
            ax.fill_between(steps, low, high, color=color, alpha=0.2)
        ax.axhline(0.5, color="k", ls=":", lw=0.8)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("budget (environment steps per run)")
        ax.set_ylabel("probability of improvement")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        if ax.has_data():
            ax.legend(fontsize=8)
    return _save(fig, path, caption)
