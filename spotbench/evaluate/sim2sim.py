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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.envs.config import EnvConfig
from spotbench.envs.rollout import EpisodeMetrics, open_loop_policy, summarize
from spotbench.errors import UsageError
from spotbench.evaluate.paired import paired_difference
from spotbench.evaluate.watch import OPEN_LOOP, Walker, load_walker, walk_episodes
from spotbench.fileio import read_json
from spotbench.scenarios import TERRAINS, parse_scenario
from spotbench.seeds import SIM2SIM, block
from spotbench.sim.config import other_engine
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


def sim2sim(
    walker: Walker,
    terrain: str,
    seconds: float,
    episodes: int,
    reference: dict[str, list[EpisodeMetrics]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """`walker` and the open-loop gait (in the walker's environment; `reference`, its episodes per
    engine, when already run) for `episodes` episodes of `seconds` on `terrain` in both engines;
    the JSON-ready result (module docstring)."""
    if terrain not in TERRAINS:
        raise UsageError(f"unknown terrain {terrain!r}: choose one of {', '.join(TERRAINS)}")
    if episodes < 1:
        raise UsageError(f"episodes must be positive, got {episodes}")
    own, other = walker.engine, other_engine(walker.engine)
    seeds = block(SIM2SIM, episodes)
    gait = replace(walker, label=OPEN_LOOP, policy=open_loop_policy())

    def run(who: Walker, engine: str) -> list[EpisodeMetrics]:
        if progress is not None:
            progress(f"{who.label} in {engine}: {episodes} episodes of {seconds:g} s on {terrain} terrain")
        return walk_episodes(who, terrain, seconds, episodes, seeds[0], randomize=True, engine=engine)

    rows = {engine: run(walker, engine) for engine in (own, other)}
    if reference is None:
        reference = {engine: run(gait, engine) for engine in (own, other)}
    beats = {engine: _beats_open_loop(rows[engine], reference[engine]) for engine in (own, other)}
    config = walker.env_config(terrain, True, seconds)
    return {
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


def sim2sim_path(
    path: Path,
    episodes: int = 10,
    terrain: str | None = None,
    seconds: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """sim2sim() of the policy at `path` (a run directory or an export, as `walk --policy` takes),
    on its training terrain and for its run's episode length unless told otherwise."""
    path = Path(path)
    walker = load_walker(path)
    result = sim2sim(
        walker,
        terrain or training_terrain(walker),
        seconds if seconds is not None else episode_seconds(path, walker),
        episodes,
        progress=progress,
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
    lines = [
        f"{result['policy']} ({result.get('path', '')}), trained in {own}, in {own} and {other}: "
        f"{len(seeds)} episodes of {result['seconds']:g} s on {result['terrain']} terrain, randomized, "
        f"seeds {seeds[0]}-{seeds[-1]}",
        f"{'metric':18} {own:>10} {other:>10} {'gap':>10} {'relative':>9} {'± 2 SE':>9}   "
        f"{'open-loop gait: ' + own:>24} {other:>10} {'relative':>9}",
    ]
    for metric in METRICS:
        p, g = result["gap"]["policy"][metric], result["gap"]["open_loop"][metric]
        lines.append(
            f"{LABELS[metric]:18} {_number(p['own']):>10} {_number(p['other']):>10} {_number(p['gap']):>10} "
            f"{_percent(p['relative']):>9} {_number(2 * p['gap_se'], 3):>9}   "
            f"{_number(g['own']):>24} {_number(g['other']):>10} {_percent(g['relative']):>9}"
        )
    for engine in (own, other):
        b = result["beats_open_loop"][engine]
        lines.append(
            f"in {engine}: return {b['gain']:+.4g} against the open-loop gait (2 SE {2 * b['gain_se']:.3g}): "
            + ("beats it" if b["learned"] else "does not beat it")
        )
    if result["survives"] is None:
        verdict = f"nothing to carry over: the policy does not beat the open-loop gait in {own}, where it trained"
    else:
        verdict = f"the policy {'survives' if result['survives'] else 'does not survive'} the change of engine"
    lines.append(f"transfer {own} -> {other}: {verdict}")
    return "\n".join(lines)
