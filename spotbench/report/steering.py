"""The report's steering section (issue 41, "Walk where it is told"): how well each algorithm's
policies walk where they are told, from the tracking evaluations a steering study writes
(RUN/eval/tracking-<scenario>-randomized.json and open-loop/<scenario>/eval/ for the commanded
open-loop gait; spotbench.evaluate.tracking), measured as the rest of the report measures (IQM over
runs, 95 % stratified-bootstrap CIs, probability of improvement).

Per run, from its episodes (each named command of spotbench.steering.TRACKING_COMMANDS held for
a whole episode on each tracking seed):

- its *tracking error* (m/s): the mean over its episodes of the episode's error (planar velocity
  RMS error + foot radius x yaw-rate RMS error, after the settling time), which is the mean over
  seeds of each seed's mean over the commands; per command, the mean over that command's seeds;
- whether it *tracks* (the steering meaning of "learns"): its per-seed errors below the commanded
  gait's on the same seeds by more than twice the standard error of the paired difference, with
  no more falls (spotbench.steering.compare_errors, the test spotbench.evaluate.tracking applies);
- its achieved mean velocities per command, its drift from the commanded pose at the end of the
  episode (position and heading) and its falls.

A commanded task is judged on this, never on eq. 5's return (which it is not paid: its reward
tracks the command instead), so a steering scenario takes no part in the paper's claims
(report/data.py paper_part). Reads JSON, draws PNGs: no simulator import (spotbench/steering.py is
the light half of the tracking protocol).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spotbench.fileio import atomic_path  # noqa: E402
from spotbench.report.aggregate import OPEN_LOOP, Estimate  # noqa: E402
from spotbench.report.data import StudyData, Tracking  # noqa: E402
from spotbench.report.figures import COLORS  # noqa: E402
from spotbench.report.markdown import fmt, fmt_estimate, fmt_probability, table  # noqa: E402
from spotbench.report.stats import iqm, iqm_ci, probability_of_improvement, probability_of_improvement_ci  # noqa: E402
from spotbench.scenarios import is_steering  # noqa: E402
from spotbench.steering import (  # noqa: E402
    OPEN_LOOP_LABEL,
    SETTLE_S,
    TRACKING_COMMANDS,
    TrackingComparison,
    TrackingEpisode,
    commanded_pose,
    compare_errors,
    seed_means,
)

Key = tuple[str, str, int]
"""(algorithm, scenario, seed) of a run."""
GAIT = "commanded gait"
"""The reference's name in the tables (spotbench.steering.OPEN_LOOP_LABEL in full)."""


def figure_name(scenario: str) -> str:
    return f"fig_steering_{scenario}.png"


def steering_scenarios(data: StudyData) -> list[str]:
    """The study's steering scenarios, in the report's order."""
    return [sc for sc in data.scenarios if is_steering(sc)]


# --- per run ------------------------------------------------------------------------------------


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else math.nan


def tracking_error(tracking: Tracking, command: str | None = None) -> float:
    """The mean tracking error (m/s) over the episodes (of one command, when given); NaN for none."""
    return _mean([e.error for e in tracking.episodes if command in (None, e.command_name)])


def achieved(tracking: Tracking, command: str) -> tuple[float, float, float]:
    """The mean achieved (vx, vy, wz) over one command's episodes."""
    group = [e for e in tracking.episodes if e.command_name == command]
    return _mean([e.mean_vx for e in group]), _mean([e.mean_vy for e in group]), _mean([e.mean_wz for e in group])


def drift(tracking: Tracking) -> tuple[float, float]:
    """The mean distance (m) from the commanded pose and the mean absolute heading error (rad)
    at the end of the episodes."""
    return _mean([e.drift for e in tracking.episodes]), _mean([abs(e.heading_drift) for e in tracking.episodes])


def falls(tracking: Tracking) -> int:
    return sum(e.fall for e in tracking.episodes)


def against_gait(run: Tracking, gait: Tracking | None) -> TrackingComparison | str:
    """The run's tracking paired seed by seed with the commanded gait's, or why it cannot be."""
    if gait is None:
        return "no data: the commanded gait has no tracking evaluation"
    try:
        comparison = compare_errors(
            seed_means([(e.seed, e.error) for e in run.episodes]),
            seed_means([(e.seed, e.error) for e in gait.episodes]),
            falls(run),
            falls(gait),
        )
    except ValueError:
        return "not paired: its tracking seeds are not the gait's"
    if not (math.isfinite(comparison.gain) and math.isfinite(comparison.policy_error)):
        return "no data: no settled step to score"
    return comparison


@dataclass(frozen=True)
class Cell:
    """The tracking evaluations behind one algorithm (or the gait) in one steering scenario."""

    runs: dict[int, Tracking]
    """By seed: each finished run's tracking evaluation."""
    missing: list[int]
    """Seeds of finished runs without one."""


def cell(data: StudyData, algo: str, scenario: str) -> Cell:
    runs, missing = {}, []
    for seed in range(data.spec.seeds):
        run = data.runs.get((algo, scenario, seed))
        if run is None:
            continue
        if run.tracking is None:
            missing.append(seed)
        else:
            runs[seed] = run.tracking
    return Cell(runs, missing)


def _estimate(values: Sequence[float]) -> Estimate:
    return Estimate(iqm(values), *iqm_ci([values]))


def representative(runs: dict[int, Tracking]) -> int | None:
    """The seed of the median-error run (the lower middle one of an even count; the lower seed on a
    tie); None for no run with a finite error."""
    scored = sorted((tracking_error(t), seed) for seed, t in runs.items() if math.isfinite(tracking_error(t)))
    return scored[(len(scored) - 1) // 2][1] if scored else None


# --- the section --------------------------------------------------------------------------------


def _commands(data: StudyData, scenario: str) -> list[str]:
    """The named commands in the protocol's order, then any other command the files hold."""
    held: dict[str, None] = {}
    trackings = [*cell_all(data, scenario).values()]
    for t in trackings:
        for e in t.episodes:
            held.setdefault(e.command_name)
    return [c for c in TRACKING_COMMANDS if c in held] + [c for c in held if c not in TRACKING_COMMANDS]


def cell_all(data: StudyData, scenario: str) -> dict[str, Tracking]:
    """Every tracking evaluation of the scenario, named ('ARS seed 0', ..., GAIT)."""
    out = {f"{a.upper()} seed {s}": t for a in data.spec.algos for s, t in cell(data, a, scenario).runs.items()}
    gait = data.open_loop_tracking.get(scenario)
    if gait is not None:
        out[GAIT] = gait
    return out


def _command_text(command: Sequence[float]) -> str:
    vx, vy, wz = command
    return f"{_signed(vx)} m/s, {_signed(vy)} m/s, {_signed(wz)} rad/s"


def _signed(value: float) -> str:
    return "no data" if math.isnan(value) else f"{value:+.2f}".replace("+0.00", "0").replace("-0.00", "0")


def _velocity(v: tuple[float, float, float]) -> str:
    return "no data" if any(math.isnan(x) for x in v) else ", ".join(_signed(x) for x in v)


def _command_of(data: StudyData, scenario: str, name: str) -> tuple[float, float, float]:
    for t in cell_all(data, scenario).values():
        for e in t.episodes:
            if e.command_name == name:
                return e.command
    return TRACKING_COMMANDS.get(name, (math.nan, math.nan, math.nan))


def _tracks_cell(comparisons: list[TrackingComparison | str]) -> str:
    judged = [c for c in comparisons if isinstance(c, TrackingComparison)]
    if not judged:
        return "no data"
    text = f"{sum(c.tracks for c in judged)} of {len(judged)}"
    unjudged = len(comparisons) - len(judged)
    if unjudged:
        reasons = sorted({c for c in comparisons if isinstance(c, str)})
        text += f" ({unjudged} not judged: {'; '.join(reasons)})"
    return text


def _error_table(data: StudyData, scenario: str, gaps: list[str]) -> list[str]:
    gait = data.open_loop_tracking.get(scenario)
    rows = []
    for algo in data.spec.algos:
        runs = cell(data, algo, scenario).runs
        errors = [tracking_error(t) for t in runs.values()]
        comparisons = [against_gait(t, gait) for t in runs.values()]
        episodes = sum(len(t.episodes) for t in runs.values())
        gains = [c.gain for c in comparisons if isinstance(c, TrackingComparison)]
        if not runs:
            gaps.append(f"tracking of {algo.upper()} in {scenario}")
        rows.append(
            [
                algo.upper(),
                str(len(runs)),
                fmt_estimate(_estimate(errors)),
                fmt_estimate(_estimate(gains)) if gains else "no data",
                _tracks_cell(comparisons),
                f"{sum(falls(t) for t in runs.values())} of {episodes}" if runs else "no data",
            ]
        )
    if gait is None:
        gaps.append(f"tracking of the commanded gait in {scenario}")
        rows.append([GAIT, "—", "no data", "—", "—", "no data"])
    else:
        rows.append(
            [GAIT, "—", fmt(tracking_error(gait)), "0 (the reference)", "—", f"{falls(gait)} of {len(gait.episodes)}"]
        )
    header = [
        "policy",
        "runs",
        "tracking error (m/s)",
        "better than the gait by (m/s)",
        "runs that track",
        "falls (episodes)",
    ]
    return table(header, rows)


def _per_command_tables(data: StudyData, scenario: str) -> list[str]:
    gait = data.open_loop_tracking.get(scenario)
    cells = {a: cell(data, a, scenario).runs for a in data.spec.algos}
    error_rows, velocity_rows = [], []
    for name in _commands(data, scenario):
        command = _command_of(data, scenario, name)
        error_rows.append(
            [
                name,
                _command_text(command),
                fmt(tracking_error(gait, name)) if gait is not None else "no data",
                *(fmt_estimate(_estimate([tracking_error(t, name) for t in cells[a].values()])) for a in cells),
            ]
        )
        velocity_rows.append(
            [
                name,
                _velocity(command),
                _velocity(achieved(gait, name)) if gait is not None else "no data",
                *(_velocity(_iqm_velocity([achieved(t, name) for t in cells[a].values()])) for a in cells),
            ]
        )
    algos = [a.upper() for a in cells]
    return [
        f"### {scenario}: tracking error per command (m/s)",
        "",
        *table(["command", "commanded (vx, vy, wz)", GAIT, *algos], error_rows),
        f"### {scenario}: achieved velocity per command (vx m/s, vy m/s, wz rad/s)",
        "",
        "The mean body-frame velocity over the settled steps of each episode, averaged over the command's seeds; for "
        "an algorithm, the IQM over its runs of each component.",
        "",
        *table(["command", "commanded", GAIT, *algos], velocity_rows),
    ]


def _iqm_velocity(values: list[tuple[float, float, float]]) -> tuple[float, float, float]:
    if not values:
        return math.nan, math.nan, math.nan
    return iqm([v[0] for v in values]), iqm([v[1] for v in values]), iqm([v[2] for v in values])


def _improvement_table(data: StudyData, scenario: str) -> list[str]:
    """P(row's tracking error lower than column's), over the runs of the scenario: the claims'
    probability of improvement on the negated errors (lower is better)."""
    gait = data.open_loop_tracking.get(scenario)
    negated = {a: [[-tracking_error(t) for t in cell(data, a, scenario).runs.values()]] for a in data.spec.algos}
    reference = [[-tracking_error(gait)]] if gait is not None else [[]]
    rows = []
    for a in data.spec.algos:
        cells = []
        for b in data.spec.algos:
            x, y = negated[a], negated[b]
            cells.append(
                "—"
                if a == b
                else fmt_probability(probability_of_improvement(x, y), *probability_of_improvement_ci(x, y))
            )
        x = negated[a]
        cells.append(
            fmt_probability(probability_of_improvement(x, reference), *probability_of_improvement_ci(x, reference))
        )
        rows.append([a.upper(), *cells])
    return [
        f"### {scenario}: probability of improvement (lower tracking error)",
        "",
        "The probability (0 to 1) that a run of the row's algorithm tracks with a lower error than a run of the "
        "column's, with its 95 % CI; against the commanded gait (one deterministic policy), the fraction of the row's "
        "runs below its error.",
        "",
        *table(["P(row lower than column)", *(a.upper() for a in data.spec.algos), GAIT], rows),
    ]


def _drift_table(data: StudyData, scenario: str) -> list[str]:
    gait = data.open_loop_tracking.get(scenario)
    rows = []
    for algo in data.spec.algos:
        runs = cell(data, algo, scenario).runs.values()
        position, heading = [drift(t)[0] for t in runs], [drift(t)[1] for t in runs]
        rows.append([algo.upper(), fmt_estimate(_estimate(position)), fmt_estimate(_estimate(heading))])
    rows.append([GAIT, *((fmt(v) for v in drift(gait)) if gait is not None else ("no data", "no data"))])
    return [
        f"### {scenario}: drift after the episode",
        "",
        "Where each episode ended against where the command, integrated from the start pose, would have put the "
        "body: the distance (m) and the absolute heading error (rad), averaged over the episodes (every command, every "
        "seed); for an algorithm, the IQM over its runs with its 95 % CI.",
        "",
        *table(["policy", "position drift (m)", "heading drift (rad)"], rows),
    ]


def steering_section(data: StudyData, out: Path) -> list[str]:
    """The report's section; nothing for a study without a steering scenario."""
    scenarios = steering_scenarios(data)
    if not scenarios:
        return []
    seeds = sorted({len(t.seeds) for sc in scenarios for t in cell_all(data, sc).values()})
    per = "no" if not seeds else str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]} to {seeds[-1]}"
    lines = [
        "## Steering: walking where it is told",
        "",
        f"Each final policy and the {OPEN_LOOP_LABEL} (zero action, the command given to the gait) hold each of the "
        f"{len(TRACKING_COMMANDS)} named commands for a whole episode on each of {per} held-out tracking seeds "
        "(randomized physics; a seed draws the same ground, physics and sensor noise for every policy, so the "
        f"errors pair). After {SETTLE_S:g} s of settling, an episode's *tracking error* (m/s) is the RMS error of "
        "the planar body velocity plus the foot radius times the RMS error of the yaw rate (each averaged over the "
        "last gait period first); a run's is its mean over the episodes, and the tables give the IQM over runs "
        "with its 95 % stratified-bootstrap CI. A run *tracks* when its per-seed error (the mean over the commands) "
        "is below the commanded gait's on the same seeds by more than twice the standard error of the paired "
        "difference, with no more falls than the gait; *better than the gait by* is that paired difference, the "
        "gait's error minus the run's (IQM over runs). A commanded task is judged on this, not on eq. 5's return, "
        "which its reward replaces with command tracking: the paper's claims leave steering scenarios out.",
        "",
    ]
    gaps: list[str] = []
    for scenario in scenarios:
        lines += [f"### {scenario}: tracking error per algorithm", "", *_error_table(data, scenario, gaps)]
        for algo in data.spec.algos:
            missing = cell(data, algo, scenario).missing
            if missing:
                gaps.append(
                    f"tracking of {algo.upper()} seed{'s' if len(missing) > 1 else ''} "
                    f"{', '.join(map(str, missing))} in {scenario} (finished, not evaluated)"
                )
        lines += _per_command_tables(data, scenario)
        lines += _improvement_table(data, scenario)
        lines += _drift_table(data, scenario)
        lines += _paths_figure(data, scenario, out)
    if gaps:
        lines += [f"No data (no tracking evaluation there yet): {'; '.join(gaps)}.", ""]
    return lines


def steering_summary(data: StudyData) -> list[str]:
    """The summary's table for a study's steering scenarios: per algorithm, its tracking error and
    how many runs track, beside the commanded gait's error."""
    rows = []
    for scenario in steering_scenarios(data):
        gait = data.open_loop_tracking.get(scenario)
        for algo in data.spec.algos:
            runs = cell(data, algo, scenario).runs.values()
            rows.append(
                [
                    scenario,
                    algo.upper(),
                    fmt_estimate(_estimate([tracking_error(t) for t in runs])),
                    fmt(tracking_error(gait)) if gait is not None else "no data",
                    _tracks_cell([against_gait(t, gait) for t in runs]),
                ]
            )
    return table(["scenario", "policy", "tracking error (m/s)", "commanded gait's", "runs that track"], rows)


# --- the figure ---------------------------------------------------------------------------------


def _episode(tracking: Tracking, command: str, seed: int) -> TrackingEpisode | None:
    return next((e for e in tracking.episodes if e.command_name == command and e.seed == seed), None)


def _paths_figure(data: StudyData, scenario: str, out: Path) -> list[str]:
    """The top-down figure of commanded against walked paths and its Markdown; a line saying why
    there is none when no tracking evaluation holds a path."""
    gait = data.open_loop_tracking.get(scenario)
    shown: dict[str, tuple[str, Tracking]] = {}
    for algo in data.spec.algos:
        runs = cell(data, algo, scenario).runs
        seed = representative(runs)
        if seed is not None:
            shown[algo] = (f"{algo.upper()} seed {seed} (median error)", runs[seed])
    if gait is not None:
        shown[OPEN_LOOP] = (GAIT, gait)
    if not shown:
        return [f"No paths to draw for {scenario}: no tracking evaluation.", ""]
    first = (gait or next(iter(shown.values()))[1]).seeds[0]
    commands = _commands(data, scenario)
    _draw_paths(shown, commands, first, out / figure_name(scenario), scenario)
    medians = ", ".join(label.split(" (")[0] for key, (label, _) in shown.items() if key != OPEN_LOOP)
    return [
        f"### {scenario}: commanded against walked paths",
        "",
        f"Seen from above, on the first tracking seed ({first}): per named command, the path the command puts the body "
        "on from the start pose (integrated over the episode, dashed), the commanded gait's walked path and that of "
        f"each algorithm's median-error run ({medians or 'none'}); an arrow gives the heading at the end, a cross "
        "a fall.",
        "",
        f"![commanded against walked paths]({figure_name(scenario)})",
        "",
    ]


def _draw_paths(
    shown: dict[str, tuple[str, Tracking]], commands: list[str], seed: int, path: Path, scenario: str
) -> Path:
    cols = min(5, max(1, len(commands)))
    rows = int(math.ceil(len(commands) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 3.0 * rows + 0.6), squeeze=False)
    for ax, name in zip(axes.flat, commands):
        episodes = {key: _episode(t, name, seed) for key, (_, t) in shown.items()}
        present = [e for e in episodes.values() if e is not None and e.path]
        if not present:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(name, fontsize=9)
            ax.set_axis_off()
            continue
        start = (episodes.get(OPEN_LOOP) or present[0]).path[0]
        seconds = max(e.survival_time for e in present)
        command = present[0].command
        goal = np.array([commanded_pose(command, t, start) for t in np.linspace(0.0, seconds, 101)])
        points = [goal[:, :2]] + [np.array(e.path)[:, :2] for e in present]
        extent = float(np.ptp(np.concatenate(points), axis=0).max())
        arrow = 0.12 * max(extent, 0.1)
        _trace(ax, goal, "k", "commanded path", arrow, fall=False, dashed=True)
        for key, episode in episodes.items():
            if episode is not None and episode.path:
                _trace(ax, np.array(episode.path), COLORS.get(key, "#9467bd"), shown[key][0], arrow, episode.fall)
        ax.plot(*start[:2], "o", color="k", ms=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{name}: {_command_text(command)}", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.set_xlabel("x (m)", fontsize=7)
        ax.set_ylabel("y (m)", fontsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(commands) :]:
        ax.axis("off")
    handles, labels = [], []
    for ax in axes.flat:
        for h, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    fig.legend(handles, labels, loc="upper center", ncol=min(4, len(labels)), fontsize=8, frameon=False)
    caption = (
        f"spotbench {scenario}: commanded (dashed) against walked paths from above, tracking seed {seed}; "
        "each algorithm's median-error run; arrow: heading at the end; x: a fall"
    )
    fig.text(0.5, 0.005, caption, ha="center", va="bottom", fontsize=7, color="#444444", wrap=True)
    fig.tight_layout(rect=(0, 0.04, 1, 1 - 0.5 / fig.get_figheight()))  # the legend above, the caption below
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path


def _trace(
    ax: plt.Axes, xy_yaw: np.ndarray, color: str, label: str, arrow: float, fall: bool, dashed: bool = False
) -> None:
    """One path, an arrow along its final heading, and a cross where it fell."""
    ax.plot(xy_yaw[:, 0], xy_yaw[:, 1], color=color, lw=1.2, ls="--" if dashed else "-", label=label)
    x, y, yaw = xy_yaw[-1]
    ax.annotate(
        "",
        xy=(x + arrow * math.cos(yaw), y + arrow * math.sin(yaw)),
        xytext=(x, y),
        arrowprops={"arrowstyle": "->", "color": color, "lw": 1.0},
    )
    if fall:
        ax.plot(x, y, "x", color=color, ms=7, mew=2)
