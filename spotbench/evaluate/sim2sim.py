"""Sim-to-sim transfer (`spotbench sim2sim`): a policy evaluated deterministically in both physics
engines on the same seeds, beside the open-loop gait on those seeds in both, so that a policy's
gap can be read against the engines' own (the open-loop gait itself walks slower in MuJoCo,
docs/simulator.md).

The policy is what `walk --policy` takes (a run directory, a study run keeping its export, or an
export) and walks through the same numpy controller (evaluate/watch.py), in the environment the
export describes, on its training terrain unless told otherwise, with domain randomization on, on
the seeds of spotbench.seeds.SIM2SIM: one seed draws the same ground, link masses, frictions,
battery voltage, damping and sensor noise in both engines. Episodes last the run's own horizon
(its config.json's), or 10 s for an export that has no run beside it.

Each metric (envs/rollout.py's summary) is given per engine with the gap, from the engine the
policy was trained in to the other: absolute (other minus own), relative (over the own engine's
value; none where that is 0 or not finite) and the standard error of the paired difference. A
policy *survives* the change of engine when it still beats the open-loop gait there in the
project's one sense of "learns" (DESIGN.md): its return above the gait's, paired on the seeds, by
more than twice the standard error of the difference. A policy that does not beat the gait in its
own engine has nothing to carry over: neither survives nor fails (None).

A policy that takes a command (a steering policy, Walker.takes_command) gets all of the above, its
episodes asking for the commands the environment draws (one seed draws the same commands in both
engines), and beside it, under "tracking", the tracking evaluation of spotbench.evaluate.tracking
in both engines: each named command (TRACKING_COMMANDS, or those asked for) held for a whole
episode on each of the first `tracking_seeds` seeds of the SIM2SIM block (TRACKING_SEEDS, 8, by
default: the tracking protocol's own count, so that "tracks" is the same paired test as the
study's), the policy and the commanded open-loop gait on the same seeds and commands. Per engine:
the tracking error (m/s), drift and falls with the gap (per seed, averaged over the commands, as
the tracking comparison pairs them), the per-command errors, and whether the policy *tracks*
there (compare_tracking: below the commanded gait's error by more than 2 SE, no more falls); its
analogue of "survives" (tracking.survives): it tracks in its own engine and still does in the
other (None where it does not track in its own). The result's own "survives" stays eq. 5's, on
the episodes above. Cost: 10 commands x 8 seeds x 2 engines = 160 episodes of the run's horizon
per policy (10 s: 80 k control steps, about 2 min on one core at the stress suite's rates,
spotbench.evaluate.stress.SECONDS_PER_STEP), and as many for the gait, which a study's runs share;
with the usual 20 episodes per engine, a steering study of 15 runs takes about 40 min on one core.
Episode paths are not kept (the tracking files of spotbench.evaluate.tracking have them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.envs.config import EnvConfig
from spotbench.envs.rollout import EpisodeMetrics, open_loop_policy, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.evaluate.paired import paired_difference
from spotbench.evaluate.tracking import (
    TrackingComparison,
    TrackingEpisode,
    compare_tracking,
    evaluate_tracking,
    summarize_tracking,
)
from spotbench.evaluate.watch import OPEN_LOOP, Walker, load_walker, walk_episodes
from spotbench.fileio import read_json
from spotbench.scenarios import TERRAINS, parse_scenario
from spotbench.seeds import SIM2SIM, block
from spotbench.sim.config import other_engine
from spotbench.steering import OPEN_LOOP_LABEL, SETTLE_S, TRACKING_COMMANDS, TRACKING_SEEDS, seed_means
from spotbench.train.fingerprint import environment_provenance

RESULT_FILE = "sim2sim.json"
"""Where a study keeps a run's results: RUN/eval/sim2sim.json."""
METRICS: dict[str, str] = {
    "return_mean": "episode_return",
    "fall_rate": "fall",
    "mean_forward_velocity": "mean_forward_velocity",
    "distance": "distance",
    "energy": "energy",
    "mech_energy": "mech_energy",
    "cost_of_transport": "cost_of_transport",
    "smoothness": "smoothness",
    "posture": "posture",
    "slip": "slip",
    "survival_time": "survival_time",
}
"""Each summary metric compared, and the EpisodeMetrics field it is the mean of."""
LABELS = {
    "return_mean": "return",
    "fall_rate": "fall rate",
    "mean_forward_velocity": "speed m/s",
    "distance": "distance m",
    "energy": "energy Σu²",
    "mech_energy": "mech. energy J",
    "cost_of_transport": "cost of transport",
    "smoothness": "smoothness",
    "posture": "posture rad",
    "slip": "foot slip m/s",
    "survival_time": "survival s",
}


def episode_seconds(path: Path, walker: Walker) -> float:
    """The episode length of the run at `path` (or the run holding the export at `path`): its
    horizon; 10 s, the environment's default, for an export without a run."""
    for folder in (path, path.parent):
        config = folder / "config.json"
        record = read_json(config, what="a run's config.json") if config.is_file() else None
        env = record.get("env") if isinstance(record, dict) else None
        if isinstance(env, dict) and "horizon" in env:
            try:
                return float(env["horizon"]) * float(env.get("control_dt", walker.env_config().control_dt))
            except (TypeError, ValueError):
                raise UsageError(f"corrupt file {folder / 'config.json'}: env.horizon is not a number") from None
    return EnvConfig().horizon * walker.env_config().control_dt


def training_terrain(walker: Walker) -> str:
    """The terrain the policy trained on (its export's source scenario), flat where unknown."""
    source = walker.controller.spec.get("source", {}) if walker.controller is not None else {}
    try:
        return parse_scenario(str(source["scenario"]))[0]
    except (KeyError, ValueError):
        return "flat"


def gap(own: list[float], other: list[float]) -> dict[str, float | None]:
    """One metric in the own engine and the other, per seed in the same order: both means, the gap
    (other minus own), relative to the own engine's mean (None where that is 0 or not finite), and
    the standard error of the paired difference."""
    a, b = np.asarray(own, dtype=float), np.asarray(other, dtype=float)
    with np.errstate(invalid="ignore"):  # inf - inf: the cost of transport of two walks that made no progress
        difference, se = paired_difference(b, a)
    mean_own, mean_other = float(a.mean()), float(b.mean())
    relative = difference / abs(mean_own) if math.isfinite(mean_own) and mean_own != 0 else None
    return {"own": mean_own, "other": mean_other, "gap": difference, "relative": relative, "gap_se": se}


def _gaps(rows: dict[str, list[EpisodeMetrics]], own: str, other: str) -> dict[str, dict[str, float | None]]:
    return {
        metric: gap([float(getattr(m, field)) for m in rows[own]], [float(getattr(m, field)) for m in rows[other]])
        for metric, field in METRICS.items()
    }


def _beats_open_loop(policy: list[EpisodeMetrics], gait: list[EpisodeMetrics]) -> dict[str, Any]:
    gain, se = paired_difference(np.array([m.episode_return for m in policy]), [m.episode_return for m in gait])
    return {"gain": gain, "gain_se": se, "learned": bool(gain > 2.0 * se)}


def choose_commands(names: Sequence[str] | None) -> dict[str, tuple[float, float, float]]:
    """The named commands asked for (of TRACKING_COMMANDS, in its order), all of them by default; a
    UsageError naming an unknown one."""
    for name in names or ():
        if name not in TRACKING_COMMANDS:
            raise UsageError(f"unknown command {name!r}: choose from {', '.join(TRACKING_COMMANDS)}")
    return {name: c for name, c in TRACKING_COMMANDS.items() if not names or name in names}


def check_steering_options(walker: Walker, tracking_seeds: int | None, commands: Sequence[str] | None) -> None:
    """A UsageError where tracking options are given for a policy that takes no command."""
    if walker.takes_command:
        return
    given = [name for name, value in (("--tracking-seeds", tracking_seeds), ("--commands", commands)) if value]
    if given:
        raise UsageError(
            f"{' '.join(given)}: the policy {walker.label} takes no command (not trained in a '-steer' scenario): "
            "nothing to track"
        )


def check_settles(walker: Walker, seconds: float, hint: str = "give longer episodes (--seconds)") -> None:
    """A UsageError where a steering policy's episodes end before its tracking error starts counting."""
    if walker.takes_command and seconds <= SETTLE_S:
        raise UsageError(
            f"episodes of {seconds:g} s: a steering policy's tracking error counts only after {SETTLE_S:g} s of "
            f"settling; {hint}"
        )


def gait_of(walker: Walker) -> Walker:
    """The open-loop gait (zero action) in `walker`'s environment: the commanded gait for a steering
    policy."""
    return replace(walker, label=OPEN_LOOP_LABEL if walker.takes_command else OPEN_LOOP, policy=open_loop_policy())


def track_walker(
    walker: Walker,
    terrain: str,
    seconds: float,
    seeds: Sequence[int],
    commands: Mapping[str, Sequence[float]],
    engine: str | None = None,
) -> list[TrackingEpisode]:
    """evaluate_tracking of `walker` in its environment on `terrain`, randomized, for episodes of
    `seconds`, in `engine` (default: its own)."""
    env = SpotMicroEnv(config=walker.env_config(terrain, True, seconds, engine))
    try:
        return evaluate_tracking(env, walker.policy, seeds, commands)
    finally:
        env.close()


def tracking_episodes(rows: Sequence[dict[str, Any]]) -> list[TrackingEpisode]:
    """TrackingEpisodes from their JSON records (a sim2sim result's, without paths)."""
    return [TrackingEpisode(**{**row, "command": tuple(row["command"])}) for row in rows]


def _tracking_gaps(rows: dict[str, list[TrackingEpisode]], own: str, other: str) -> dict[str, Any]:
    """The tracking error, drift and fall rate, per seed, in both engines with the gap; and each
    command's mean error in both."""
    out: dict[str, Any] = {
        metric: gap(*(list(seed_means((e.seed, getattr(e, key)) for e in rows[x]).values()) for x in (own, other)))
        for metric, key in (("error", "error"), ("drift", "drift"), ("fall_rate", "fall"))
    }
    per_command: dict[str, dict[str, float]] = {}
    for name in dict.fromkeys(e.command_name for e in rows[own]):
        a, b = (float(np.mean([e.error for e in rows[x] if e.command_name == name])) for x in (own, other))
        per_command[name] = {"own": a, "other": b, "gap": b - a}
    out["commands"] = per_command
    return out


def _compact(episode: TrackingEpisode) -> dict[str, Any]:
    """An episode's record without its path (a sim2sim file holds hundreds)."""
    return {k: v for k, v in episode.as_dict().items() if k != "path"}


def sim2sim_tracking(
    walker: Walker,
    terrain: str,
    seconds: float,
    seeds: Sequence[int],
    commands: Mapping[str, Sequence[float]],
    reference: dict[str, list[TrackingEpisode]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """A steering `walker` and the commanded open-loop gait (`reference`, its episodes per engine,
    when already run) tracking `commands` on `seeds` in both engines: the result's "tracking"
    entry (module docstring)."""
    own, other = walker.engine, other_engine(walker.engine)
    gait = gait_of(walker)

    def run(who: Walker, engine: str) -> list[TrackingEpisode]:
        if progress is not None:
            progress(
                f"{who.label} in {engine}: tracking {len(commands)} commands x {len(seeds)} seeds, episodes of "
                f"{seconds:g} s on {terrain} terrain"
            )
        return track_walker(who, terrain, seconds, seeds, commands, engine)

    rows = {engine: run(walker, engine) for engine in (own, other)}
    if reference is None:
        reference = {engine: run(gait, engine) for engine in (own, other)}
    comparison: dict[str, TrackingComparison] = {
        engine: compare_tracking(rows[engine], reference[engine]) for engine in (own, other)
    }
    return {
        "commands": {name: list(c) for name, c in commands.items()},
        "seeds": list(seeds),
        "settle_s": SETTLE_S,
        "reference": gait.label,
        "summary": {
            "policy": {engine: summarize_tracking(rows[engine]) for engine in (own, other)},
            "open_loop": {engine: summarize_tracking(reference[engine]) for engine in (own, other)},
        },
        "gap": {"policy": _tracking_gaps(rows, own, other), "open_loop": _tracking_gaps(reference, own, other)},
        "comparison": {engine: comparison[engine].as_dict() for engine in (own, other)},
        "survives": comparison[other].tracks if comparison[own].tracks else None,
        "episodes": {
            "policy": {engine: [_compact(e) for e in rows[engine]] for engine in (own, other)},
            "open_loop": {engine: [_compact(e) for e in reference[engine]] for engine in (own, other)},
        },
    }


def sim2sim(
    walker: Walker,
    terrain: str,
    seconds: float,
    episodes: int,
    reference: dict[str, list[EpisodeMetrics]] | None = None,
    progress: Callable[[str], None] | None = None,
    tracking_seeds: int | None = None,
    commands: Sequence[str] | None = None,
    tracking_reference: dict[str, list[TrackingEpisode]] | None = None,
) -> dict[str, Any]:
    """`walker` and the open-loop gait (in the walker's environment; `reference`, its episodes per
    engine, when already run) for `episodes` episodes of `seconds` on `terrain` in both engines;
    the JSON-ready result (module docstring). For a steering walker also its "tracking" in both
    engines: the named `commands` (all by default) on `tracking_seeds` seeds (TRACKING_SEEDS by
    default), the commanded gait's from `tracking_reference` when already run; a UsageError where
    tracking options are given for a walker that takes no command."""
    if terrain not in TERRAINS:
        raise UsageError(f"unknown terrain {terrain!r}: choose one of {', '.join(TERRAINS)}")
    if episodes < 1:
        raise UsageError(f"episodes must be positive, got {episodes}")
    if tracking_seeds is not None and tracking_seeds < 1:
        raise UsageError(f"tracking seeds must be positive, got {tracking_seeds}")
    check_steering_options(walker, tracking_seeds, commands)
    check_settles(walker, seconds)
    chosen = choose_commands(commands)
    own, other = walker.engine, other_engine(walker.engine)
    seeds = block(SIM2SIM, episodes)
    gait = gait_of(walker)

    def run(who: Walker, engine: str) -> list[EpisodeMetrics]:
        if progress is not None:
            progress(f"{who.label} in {engine}: {episodes} episodes of {seconds:g} s on {terrain} terrain")
        return walk_episodes(who, terrain, seconds, episodes, seeds[0], randomize=True, engine=engine)

    rows = {engine: run(walker, engine) for engine in (own, other)}
    if reference is None:
        reference = {engine: run(gait, engine) for engine in (own, other)}
    beats = {engine: _beats_open_loop(rows[engine], reference[engine]) for engine in (own, other)}
    config = walker.env_config(terrain, True, seconds)
    result: dict[str, Any] = {
        "policy": walker.label,
        "trained_in": own,
        "transferred_to": other,
        "terrain": terrain,
        "sensing": "contact" if walker.contact_sensing else "no-contact",
        "randomize": True,
        "seconds": seconds,
        "horizon": config.horizon,
        "seeds": seeds,
        "summary": {
            "policy": {engine: summarize(rows[engine]) for engine in (own, other)},
            "open_loop": {engine: summarize(reference[engine]) for engine in (own, other)},
        },
        "gap": {"policy": _gaps(rows, own, other), "open_loop": _gaps(reference, own, other)},
        "beats_open_loop": beats,
        "survives": beats[other]["learned"] if beats[own]["learned"] else None,
        "episodes": {
            "policy": {engine: [m.as_dict() for m in rows[engine]] for engine in (own, other)},
            "open_loop": {engine: [m.as_dict() for m in reference[engine]] for engine in (own, other)},
        },
        **environment_provenance(config),  # the code that computed it, to tell it from its run's
    }
    if walker.takes_command:
        track_seeds = block(SIM2SIM, tracking_seeds or TRACKING_SEEDS)
        result["tracking"] = sim2sim_tracking(
            walker, terrain, seconds, track_seeds, chosen, tracking_reference, progress
        )
    return result


def sim2sim_path(
    path: Path,
    episodes: int = 10,
    terrain: str | None = None,
    seconds: float | None = None,
    progress: Callable[[str], None] | None = None,
    tracking_seeds: int | None = None,
    commands: Sequence[str] | None = None,
) -> dict[str, Any]:
    """sim2sim() of the policy at `path` (a run directory or an export, as `walk --policy` takes),
    on its training terrain and for its run's episode length unless told otherwise; a steering
    policy's tracking on `tracking_seeds` seeds of `commands` (sim2sim's defaults)."""
    path = Path(path)
    walker = load_walker(path)
    result = sim2sim(
        walker,
        terrain or training_terrain(walker),
        seconds if seconds is not None else episode_seconds(path, walker),
        episodes,
        progress=progress,
        tracking_seeds=tracking_seeds,
        commands=commands,
    )
    return {"path": str(path), **result}


def _number(value: float | None, digits: int = 4) -> str:
    return "—" if value is None or math.isnan(value) else f"{value:.{digits}g}"


def _percent(value: float | None) -> str:
    return "—" if value is None or math.isnan(value) else f"{100 * value:+.1f} %"


def format_sim2sim(result: dict[str, Any]) -> str:
    """The result as a table for people: per metric, the policy in both engines with its gap, and
    the open-loop gait's gap on the same seeds; then whether the policy beats the gait in each."""
    own, other = result["trained_in"], result["transferred_to"]
    seeds = result["seeds"]
    gait = "commanded gait" if "tracking" in result else "open-loop gait"
    lines = [
        f"{result['policy']} ({result.get('path', '')}), trained in {own}, in {own} and {other}: "
        f"{len(seeds)} episodes of {result['seconds']:g} s on {result['terrain']} terrain, randomized, "
        f"seeds {seeds[0]}-{seeds[-1]}" + (", the commands the environment draws" if "tracking" in result else ""),
        f"{'metric':18} {own:>10} {other:>10} {'gap':>10} {'relative':>9} {'± 2 SE':>9}   "
        f"{gait + ': ' + own:>24} {other:>10} {'relative':>9}",
    ]
    for metric in METRICS:
        lines.append(_gap_row(LABELS[metric], result["gap"]["policy"][metric], result["gap"]["open_loop"][metric]))
    for engine in (own, other):
        b = result["beats_open_loop"][engine]
        lines.append(
            f"in {engine}: return {b['gain']:+.4g} against the {gait} (2 SE {2 * b['gain_se']:.3g}): "
            + ("beats it" if b["learned"] else "does not beat it")
        )
    if result["survives"] is None:
        verdict = f"nothing to carry over: the policy does not beat the {gait} in {own}, where it trained"
    else:
        verdict = f"the policy {'survives' if result['survives'] else 'does not survive'} the change of engine"
    lines.append(f"transfer {own} -> {other}: {verdict}")
    if "tracking" in result:
        lines += ["", *format_tracking(result)]
    return "\n".join(lines)


def _gap_row(label: str, p: dict[str, Any], g: dict[str, Any]) -> str:
    """One row of a gap table: the policy's value in both engines, its gap (absolute, relative,
    2 SE), then the open-loop gait's in both and its relative gap."""
    return (
        f"{label:18} {_number(p['own']):>10} {_number(p['other']):>10} {_number(p['gap']):>10} "
        f"{_percent(p['relative']):>9} {_number(2 * p['gap_se'], 3):>9}   "
        f"{_number(g['own']):>24} {_number(g['other']):>10} {_percent(g['relative']):>9}"
    )


def format_tracking(result: dict[str, Any]) -> list[str]:
    """A steering policy's tracking in both engines, for people: per command its error in each
    engine with the gap beside the commanded gait's; then the tracking error, drift and fall rate
    (per seed, over the commands) with their gaps; whether it tracks in each; and the transfer."""
    own, other = result["trained_in"], result["transferred_to"]
    t = result["tracking"]
    seeds = t["seeds"]
    mine, gait = t["gap"]["policy"], t["gap"]["open_loop"]
    lines = [
        f"tracking: {len(t['commands'])} named commands, each held for an episode, x {len(seeds)} seeds "
        f"({seeds[0]}-{seeds[-1]}), errors after {t['settle_s']:g} s; beside the {t['reference']} on the same",
        f"{'tracking error m/s':18} {own:>10} {other:>10} {'gap':>10} {'relative':>9} {'± 2 SE':>9}   "
        f"{'commanded gait: ' + own:>24} {other:>10} {'relative':>9}",
    ]
    for name, p in mine["commands"].items():
        g = gait["commands"][name]
        relative = p["gap"] / abs(p["own"]) if math.isfinite(p["own"]) and p["own"] != 0 else None
        g_relative = g["gap"] / abs(g["own"]) if math.isfinite(g["own"]) and g["own"] != 0 else None
        lines.append(
            f"{'  ' + name:18} {_number(p['own']):>10} {_number(p['other']):>10} {_number(p['gap']):>10} "
            f"{_percent(relative):>9} {'':>9}   {_number(g['own']):>24} {_number(g['other']):>10} "
            f"{_percent(g_relative):>9}"
        )
    for metric, label in (("error", "all commands"), ("drift", "drift m"), ("fall_rate", "fall rate")):
        lines.append(_gap_row(label, mine[metric], gait[metric]))
    for engine in (own, other):
        c = t["comparison"][engine]
        lines.append(
            f"in {engine}: tracking error {_number(c['policy_error'])} m/s against the commanded gait's "
            f"{_number(c['gait_error'])}: gain {c['gain']:+.4g} (2 SE {2 * c['gain_se']:.3g}), falls "
            f"{c['policy_falls']} against {c['gait_falls']}: " + ("tracks" if c["tracks"] else "does not track")
        )
    if t["survives"] is None:
        verdict = f"nothing to carry over: the policy does not track in {own}, where it trained"
    else:
        verdict = f"the policy {'still tracks' if t['survives'] else 'no longer tracks'} in {other}"
    lines.append(f"tracking transfer {own} -> {other}: {verdict}")
    return lines
