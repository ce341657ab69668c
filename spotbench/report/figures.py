"""The report's figures (PNG), one function per figure of the paper."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spotbench.report.data import StudyData, cross_condition, own_condition  # noqa: E402
from spotbench.report.stats import iqm, stratified_bootstrap_ci  # noqa: E402

COLORS = {"ars": "#1f77b4", "sac": "#2ca02c", "ppo": "#d62728", "open-loop": "#7f7f7f"}


def _save(fig: plt.Figure, path: Path, caption: str) -> Path:
    fig.text(0.5, 0.005, caption, ha="center", va="bottom", fontsize=7, color="#444444", wrap=True)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def learning_curves(data: StudyData, path: Path, caption: str) -> Path:
    """Figure 2: IQM over seeds of the evaluation return, 95 % bootstrap band, per scenario."""
    scenarios = data.scenarios
    cols = min(2, len(scenarios))
    rows = int(np.ceil(len(scenarios) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows), squeeze=False)
    for ax, scenario in zip(axes.flat, scenarios):
        baseline = None
        for algo in data.spec["algos"]:
            curves = [data.runs[(algo, scenario, s)].curve for s in range(data.spec["seeds"]) if (algo, scenario, s) in data.runs]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            steps = np.mean([[r["env_steps"] for r in c[:n]] for c in curves], axis=0)
            returns = np.array([[r["return_mean"] for r in c[:n]] for c in curves])
            centre = [iqm(returns[:, i]) for i in range(n)]
            band = np.array([stratified_bootstrap_ci([returns[:, i]]) for i in range(n)])
            ax.plot(steps, centre, color=COLORS[algo], label=algo.upper())
            ax.fill_between(steps, band[:, 0], band[:, 1], color=COLORS[algo], alpha=0.2)
            baseline = curves[0][0]["baseline_return"]
        if baseline is not None:
            ax.axhline(baseline, color=COLORS["open-loop"], ls="--", lw=1, label="open-loop gait")
        ax.set_title(scenario)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("evaluation return (IQM)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(scenarios):]:
        ax.axis("off")
    return _save(fig, path, caption)


def _grouped_bars(ax: plt.Axes, data: StudyData, groups: list[tuple[str, str, str]], metric: str, with_open_loop: bool = True) -> None:
    """Bars per algorithm (IQM over seeds, 95 % CI) for each (label, scenario, condition)."""
    names = list(data.spec["algos"]) + (["open-loop"] if with_open_loop else [])
    width = 0.8 / len(names)
    for k, algo in enumerate(names):
        centres, lows, highs = [], [], []
        for _, scenario, condition in groups:
            if algo == "open-loop":
                value = data.open_loop.get(scenario, {}).get(condition, {}).get(metric, np.nan)
                centres.append(value)
                lows.append(value)
                highs.append(value)
                continue
            scores = data.scores(algo, scenario, condition, metric)
            centres.append(iqm(scores))
            low, high = stratified_bootstrap_ci([scores]) if scores else (np.nan, np.nan)
            lows.append(low)
            highs.append(high)
        x = np.arange(len(groups)) + (k - (len(names) - 1) / 2) * width
        c = np.array(centres)
        err = np.array([c - np.array(lows), np.array(highs) - c])
        ax.bar(x, c, width, color=COLORS[algo], label=algo.upper() if algo != "open-loop" else "open-loop gait", yerr=np.nan_to_num(err), capsize=2)
    ax.set_xticks(np.arange(len(groups)), [g[0] for g in groups], fontsize=8)
    ax.grid(axis="y", alpha=0.3)


def slip_and_falls(data: StudyData, path: Path, caption: str) -> Path:
    """Figure 3: foot slip (a) and fall rate (b) per algorithm and scenario."""
    groups = [(sc, sc, own_condition(sc)) for sc in data.scenarios]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    _grouped_bars(axes[0], data, groups, "slip")
    axes[0].set_title("(a) foot slip: stance-foot horizontal speed (m/s)")
    _grouped_bars(axes[1], data, groups, "fall_rate")
    axes[1].set_title("(b) fall rate")
    axes[1].set_ylim(0, 1.05)
    axes[0].legend(fontsize=8)
    return _save(fig, path, caption)


def normalized(data: StudyData, metric: str, reference: str) -> dict[str, tuple[float, float, float]]:
    """Per algorithm: IQM and stratified CI over all runs of metric / reference's metric in the
    same scenario (reference 'open-loop' or an algorithm's IQM)."""
    out = {}
    for algo in data.spec["algos"]:
        tasks = []
        for sc in data.scenarios:
            cond = own_condition(sc)
            if reference == "open-loop":
                ref = data.open_loop.get(sc, {}).get(cond, {}).get(metric, np.nan)
            else:
                ref = iqm(data.scores(reference, sc, cond, metric))
            scores = np.array(data.scores(algo, sc, cond, metric), dtype=float)
            if scores.size and np.isfinite(ref) and ref > 0:
                tasks.append(scores / ref)
        if tasks:
            out[algo] = (iqm(np.concatenate(tasks)), *stratified_bootstrap_ci(tasks))
    return out


ENERGY_METRICS = (("energy", "energy, paper's mean Σu² per step"), ("mech_energy", "mechanical energy Σ|τ·q̇|·dt"), ("smoothness", "smoothness, mean Σq̈² per step"))


def energy_and_smoothness(data: StudyData, path: Path, caption: str) -> Path:
    """Figure 4: energy and smoothness, normalised to the open-loop gait = 1 and to ARS = 1."""
    references = ["open-loop"] + (["ars"] if "ars" in data.spec["algos"] else [])
    fig, axes = plt.subplots(len(references), len(ENERGY_METRICS), figsize=(12, 3.3 * len(references)), squeeze=False)
    for r, reference in enumerate(references):
        for m, (metric, title) in enumerate(ENERGY_METRICS):
            ax = axes[r, m]
            values = normalized(data, metric, reference)
            algos = list(values)
            if not algos:
                ax.text(0.5, 0.5, f"not defined: the {reference} value is 0", ha="center", va="center", transform=ax.transAxes, fontsize=9)
                ax.set_axis_off()
                ax.set_title(f"{title}\n(normalised: {reference} = 1)", fontsize=9)
                continue
            c = np.array([values[a][0] for a in algos])
            err = np.array([c - [values[a][1] for a in algos], [values[a][2] for a in algos] - c])
            ax.bar([a.upper() for a in algos], c, color=[COLORS[a] for a in algos], yerr=np.nan_to_num(err), capsize=3)
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
            ax.set_title(f"{title}\n(normalised: {reference} = 1)", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
    return _save(fig, path, caption)


def terrain_performance(data: StudyData, path: Path, caption: str) -> Path:
    """Figure 5: return per training scenario in its own terrain (randomised and nominal) and on
    the other terrain."""
    groups = []
    for sc in data.scenarios:
        terrain = sc.split("-")[0]
        other = "rough" if terrain == "flat" else "flat"
        groups += [(f"{sc}\nrandomized", sc, own_condition(sc)), (f"{sc}\nnominal", sc, own_condition(sc, False)), (f"{sc}\n-> {other}", sc, cross_condition(sc))]
    fig, ax = plt.subplots(figsize=(max(7, 1.6 * len(groups)), 4))
    _grouped_bars(ax, data, groups, "return_mean")
    ax.set_ylabel("evaluation return (IQM over seeds)")
    ax.set_title("performance per terrain and sensing (trained scenario -> evaluation condition)")
    ax.legend(fontsize=8)
    return _save(fig, path, caption)
