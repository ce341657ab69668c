"""Would it survive the robot? The stress suite (`spotbench stress`): a policy, and beside it the
open-loop gait on the same episodes, under perturbation families beyond the training
randomization (spotbench.sim.perturbations), each at its nominal level and at increasing levels.

The families and their levels are spotbench/evaluate/stress_families.FAMILIES, the one list (the
issue's: nominal and at least three increasing levels each), chosen past training's ranges
(battery 7.0-8.4 V, friction 0.8-1.5, link masses +-20 %, the configured sensor noise) and towards
what the field uses: RWRL's delays and stuck sensors (a stuck reading holds its last value for
5 control steps, 100 ms), legged_gym's pushes (its 1 m/s kick is 2.4 N·s on this 2.4 kg robot; a
push comes every 2-4 s at random, to a random side), payloads of 10-30 % of the robot, and for a
flat-trained policy the rough ground itself (the paper's "terrain variation"). The engine swap is
sim2sim's (spotbench.evaluate.sim2sim), run on the stress seeds like every other level, so that
it is paired with the nominal and with the gait.

Every level runs the same episodes (seeds of spotbench.seeds.STRESS; one seed draws the same ground,
physics and noise at every level: a perturbation's own draws come from a generator of its own),
with domain randomization on (the training distribution is the nominal level), in the policy's
training terrain and engine, for its run's episode length. Per policy and condition: return, fall
rate, speed, distance, and the return normalized by the policy's own nominal return (None where
that is not positive).

Episode counts (EPISODES), from a pilot (scripts/stress_pilot.py, 16 episodes per condition, on
SAC flat-contact seeds 0 and 1, ARS rough-no-contact seeds 0 and 1 and the gait beside each, at the
nominal and at IMU noise 8x, friction 0.3 and 2 N·s pushes). The verdicts are over seeds (5 runs
per algorithm and scenario), so a run's own estimate only has to be precise next to the spread
between seeds. With n episodes a normalized return's standard error is sd / sqrt(n), sd the
standard deviation over episodes of (level_i - R nominal_i) / mean(nominal) (the delta method for
R, a ratio of paired means). On flat ground sd was 0.04-0.11, and 0.26-0.28 under pushes (falls),
against seed-to-seed differences of 0.09-0.17 between SAC's two seeds: 12 episodes give 0.03 and
0.08, enough. On rough ground the nominal return is small (37-99) and falls cost 20 each, so sd
was 0.5-1.5 for ARS and up to 2.9 for the gait: every episode helps, so rough ground gets what the
budget leaves, 20 episodes (0.1-0.35 for the policies; a family's robustness averages 3-4 levels
and a claim several families and 10 runs, which shrinks it further). The whole verdict study (30
policies and one gait per scenario, 38 conditions on flat ground and 37 on rough) then takes at
most 2.6 h on this 2-core machine with both cores (`spotbench stress docs/verdict-study --dry-run`),
inside the 3 h budget.

The cost estimate (`estimate_seconds`) counts every episode at its full horizon (a fall ends one
early: an upper bound) at the rate the pilot measured (SECONDS_PER_STEP): 384 episodes in 184 s on
2 workers, 2 ms per control step per worker at most, while a study trained at nice 19 and tests ran
beside it; MuJoCo's rate is PyBullet's times 2.2, the ratio `spotbench bench` shows here.

A policy that takes a command (a '-steer' run, Walker.takes_command) is judged by how it tracks
(spotbench.evaluate.tracking) at every level, beside the commanded open-loop gait on the same
seeds and commands: each of STRESS_COMMANDS (or those asked for) held for a whole episode on each
of the condition's seeds (the first of the STRESS block; TRACKING_SEEDS_ON its terrain unless told
otherwise), so that a condition costs what a paper policy's does (4 commands x 3 seeds = 12
episodes on flat ground, x 5 = 20 on rough). Per condition: the tracking error (m/s), drift and
RMS errors, means over the episodes that lasted past the settling time (a stressed robot may fall
before it: `settled` counts the others; falls are counted apart), per command too; the fall rate;
and the return of those same episodes (the steering reward, which pays tracking; beside, so that
the report's robustness curves read a steering run as they read the others). Each level's
tracking error is normalized by the walker's own nominal one (normalized_error: 1 = nothing lost,
above 1 = worse), as its return is (normalized_return). A steering walker costs what a paper one
does: on flat ground 38 conditions x 12 episodes = 456 episodes of 10 s (228 k control steps, at
most 8 min on one worker), as many for its gait; a steering study of 15 runs and its gait, about
2 h on one worker at most (`spotbench stress STUDY --dry-run` says).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.envs.config import EnvConfig
from spotbench.envs.rollout import EpisodeMetrics, evaluate_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.evaluate.sim2sim import (
    check_settles,
    check_steering_options,
    choose_commands,
    episode_seconds,
    gait_of,
    training_terrain,
)
from spotbench.evaluate.stress_families import ENGINE, FAMILY, NOMINAL, STRESS_COMMANDS, Family, choose_families
from spotbench.evaluate.tracking import TrackingEpisode, track_episode
from spotbench.evaluate.watch import Walker, load_walker
from spotbench.interrupt import die_with_parent, stop_pool
from spotbench.seeds import STRESS, block
from spotbench.sim.config import other_engine
from spotbench.steering import TRACKING_COMMANDS
from spotbench.train.fingerprint import environment_provenance

EPISODES = {"flat": 12, "rough": 20}
"""Episodes per condition on each terrain (module docstring: from the pilot)."""
SECONDS_PER_STEP = {"pybullet": 1 / 500, "mujoco": 1 / 1100}
"""Measured wall cost of one control step on one worker, at most (module docstring)."""
TRACKING_SEEDS_ON = {terrain: math.ceil(n / len(STRESS_COMMANDS)) for terrain, n in EPISODES.items()}
"""Seeds per command of a steering policy's condition: about EPISODES' episodes per condition."""


@dataclass(frozen=True)
class Job:
    """One condition of one walker: picklable, for a pool worker. `source` is what load_walker takes;
    `gait` runs the open-loop gait in that policy's environment instead of the policy."""

    source: str
    gait: bool
    terrain: str
    seconds: float
    family: str
    level: float | None
    seeds: tuple[int, ...]
    commands: tuple[str, ...] = ()
    """A steering walker's named commands (TRACKING_COMMANDS), each held on every seed; none: the
    paper's episodes, one per seed."""

    @property
    def episodes(self) -> int:
        return len(self.seeds) * max(1, len(self.commands))

    @property
    def steps(self) -> int:
        return self.episodes * max(1, int(round(self.seconds / EnvConfig().control_dt)))


@cache
def walker_of(source: str, gait: bool) -> Walker:
    """The policy at `source`, or the open-loop gait in its environment (the commanded gait for a
    steering policy); loaded once per process."""
    walker = load_walker(Path(source))
    return gait_of(walker) if gait else walker


class ReturnCountingEnv(SpotMicroEnv):
    """The environment, adding up each episode's reward (for the return of tracking episodes)."""

    episode_return = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        self.episode_return = 0.0
        return super().reset(seed=seed, options=options)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        out = super().step(action)
        self.episode_return += out[1]
        return out


def job_config(job: Job) -> EnvConfig:
    base = walker_of(job.source, job.gait).env_config(job.terrain, True, job.seconds)
    return base if job.level is None else FAMILY[job.family].config(base, job.level)


def run_job(job: Job) -> dict[str, Any]:
    """The condition's episodes, summarized, with what it changed."""
    config = job_config(job)
    policy = walker_of(job.source, job.gait).policy
    if job.commands:
        counting = ReturnCountingEnv(config=config)
        tracked: list[tuple[TrackingEpisode, float]] = []
        try:
            for name in job.commands:  # commands outer, seeds inner, as evaluate_tracking
                for seed in job.seeds:
                    episode = track_episode(counting, policy, name, TRACKING_COMMANDS[name], seed)
                    tracked.append((episode, counting.episode_return))
        finally:
            counting.close()
        summary = tracking_summary(tracked)
    else:
        env = SpotMicroEnv(config=config)
        try:
            summary = condition_summary(evaluate_policy(env, policy, list(job.seeds)))
        finally:
            env.close()
    return {
        "family": job.family,
        "level": job.level,
        "engine": config.engine,
        "terrain": config.terrain.kind,
        "perturbation": config.perturbations.changed(),
        **summary,
    }


def condition_summary(episodes: Sequence[EpisodeMetrics]) -> dict[str, Any]:
    returns = [e.episode_return for e in episodes]
    return {
        "return_mean": float(np.mean(returns)),
        "fall_rate": float(np.mean([e.fall for e in episodes])),
        "mean_forward_velocity": float(np.mean([e.mean_forward_velocity for e in episodes])),
        "distance": float(np.mean([e.distance for e in episodes])),
        "returns": returns,
        "falls": [bool(e.fall) for e in episodes],
    }


def _mean(values: Sequence[float]) -> float:
    """The mean of the finite values; NaN where there are none."""
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def tracking_summary(tracked: Sequence[tuple[TrackingEpisode, float]]) -> dict[str, Any]:
    """A steering condition's result from its (tracking episode, return) pairs (module docstring):
    the return and fall rate as condition_summary gives them, and under "tracking" the error,
    drift and RMS errors over the settled episodes, per command too, with every episode's error
    (commands outer, seeds inner) for pairing."""
    episodes = [e for e, _ in tracked]
    returns = [float(r) for _, r in tracked]
    per_command: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(e.command_name for e in episodes):
        group = [e for e in episodes if e.command_name == name]
        per_command[name] = {
            "command": list(group[0].command),
            "error": _mean([e.error for e in group]),
            "drift": _mean([e.drift for e in group]),
            "falls": int(sum(e.fall for e in group)),
        }
    return {
        "return_mean": float(np.mean(returns)),
        "fall_rate": float(np.mean([e.fall for e in episodes])),
        "returns": returns,
        "falls": [bool(e.fall) for e in episodes],
        "tracking": {
            "error": _mean([e.error for e in episodes]),
            "drift": _mean([e.drift for e in episodes]),
            **{key: _mean([getattr(e, key) for e in episodes]) for key in ("rms_vx", "rms_vy", "rms_wz")},
            "settled": int(sum(math.isfinite(e.error) for e in episodes)),
            "falls": int(sum(e.fall for e in episodes)),
            "errors": [e.error for e in episodes],
            "drifts": [e.drift for e in episodes],
            "commands": per_command,
        },
    }


def jobs_for(
    source: Path,
    walker: Walker,
    terrain: str,
    seconds: float,
    episodes: int,
    families: Iterable[Family],
    gait: bool,
    commands: Sequence[str] = (),
) -> list[Job]:
    """The nominal and every level of `families` for one walker (the policy at `source`, or with
    `gait` the open-loop gait in its environment); with `commands`, `episodes` seeds for each."""
    seeds = tuple(block(STRESS, episodes))
    names = tuple(commands)
    out = [Job(str(source), gait, terrain, seconds, NOMINAL, None, seeds, names)]
    for family in families:
        out += [
            Job(str(source), gait, terrain, seconds, family.name, level, seeds, names)
            for level in family.levels_on(terrain)
        ]
    return out


def normalized(value: float, nominal: float) -> float | None:
    """A return over the nominal return; None where the nominal is not positive (nothing to keep).
    Likewise a tracking error over the nominal tracking error."""
    return value / nominal if math.isfinite(nominal) and nominal > 0 else None


def _normalized_level(result: dict[str, Any], nominal: dict[str, Any]) -> dict[str, Any]:
    """A level's result with its return (and a steering walker's tracking error) over the nominal's."""
    out = {**result, "normalized_return": normalized(result["return_mean"], nominal["return_mean"])}
    if "tracking" in result:
        error = result["tracking"]["error"]
        out["tracking"] = {
            **result["tracking"],
            "normalized_error": normalized(error, nominal["tracking"]["error"]) if math.isfinite(error) else None,
        }
    return out


def assemble(walker: Walker, jobs: Sequence[Job], results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One walker's result (written as RUN/eval/stress.json's entry) from its jobs' results, with the
    commit and env fingerprint of the code that computed it."""
    first = jobs[0]
    nominal = next(r for r in results if r["family"] == NOMINAL)
    families: dict[str, Any] = {}
    for job, r in zip(jobs, results):
        if job.level is None:
            continue
        family = FAMILY[job.family]
        entry = families.setdefault(
            family.name,
            {
                "group": family.group,
                "label": family.label,
                "nominal_level": family.nominal_on(first.terrain),
                "levels": [],
            },
        )
        entry["levels"].append(_normalized_level(r, nominal))
    steering = {"commands": {name: list(TRACKING_COMMANDS[name]) for name in first.commands}} if first.commands else {}
    return {
        "policy": walker.label,
        "engine": walker.engine,
        "terrain": first.terrain,
        "sensing": "contact" if walker.contact_sensing else "no-contact",
        "randomize": True,
        "seconds": first.seconds,
        "seeds": list(first.seeds),
        **steering,
        "nominal": nominal,
        "families": families,
        **environment_provenance(job_config(next(j for j in jobs if j.level is None))),
    }


def run_jobs(
    jobs: Sequence[Job], workers: int, on_done: Callable[[Job, dict[str, Any]], None], desc: str = "stress"
) -> None:
    """Run the jobs, `workers` at a time in local processes (in this one for 1), with a progress bar
    in episodes; on_done(job, result) in this process as each finishes, in any order."""
    from tqdm import tqdm

    bar = tqdm(total=sum(j.episodes for j in jobs), unit="episode", desc=desc, dynamic_ncols=True)
    try:
        if workers <= 1:
            for job in jobs:
                on_done(job, run_job(job))
                bar.update(job.episodes)
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"), initializer=die_with_parent)
        try:
            futures = {pool.submit(run_job, job): job for job in jobs}
            for future in as_completed(futures):
                on_done(futures[future], future.result())
                bar.update(futures[future].episodes)
        except BaseException:
            stop_pool(pool)
            raise
        pool.shutdown(wait=True)
    finally:
        bar.close()


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def estimate_seconds(jobs: Iterable[Job], workers: int) -> float:
    """Wall seconds the jobs take at most on `workers` cores (module docstring's rates)."""
    total = sum(job.steps * SECONDS_PER_STEP[job_engine(job)] for job in jobs)
    return total / max(1, workers)


def job_engine(job: Job) -> str:
    """The engine a job runs in, known without loading anything but its walker."""
    own = walker_of(job.source, job.gait).engine
    return other_engine(own) if job.family == ENGINE else own


def walker_jobs(
    path: Path,
    episodes: int | None,
    families: Sequence[Family],
    tracking_seeds: int | None = None,
    commands: Sequence[str] | None = None,
    strict: bool = True,
) -> tuple[Walker, list[Job], list[Job]]:
    """The policy at `path` (as `walk --policy` takes), and its jobs and the gait's: its training
    terrain, its run's episode length, EPISODES on that terrain unless told otherwise; for a
    steering policy, `commands` (STRESS_COMMANDS by default) on `tracking_seeds` seeds each
    (TRACKING_SEEDS_ON its terrain by default). `strict`: a UsageError for an option that does not
    apply to this policy (`episodes` to a steering one, the tracking options to another); else
    (a study's runs) each takes the options that apply to it."""
    walker = load_walker(path)
    terrain = training_terrain(walker)
    seconds = episode_seconds(path, walker)
    if strict:
        check_steering_options(walker, tracking_seeds, commands)
        if walker.takes_command and episodes is not None:
            raise UsageError(
                f"--episodes: the policy {walker.label} takes a command and is stressed on named commands; "
                "give --tracking-seeds (seeds per command) instead"
            )
    if walker.takes_command:
        check_settles(walker, seconds, "train it with a longer horizon")
        names = tuple(choose_commands(commands or STRESS_COMMANDS))
        count = tracking_seeds or TRACKING_SEEDS_ON[terrain]
    else:
        names, count = (), episodes or EPISODES[terrain]
    return (
        walker,
        jobs_for(path, walker, terrain, seconds, count, families, gait=False, commands=names),
        jobs_for(path, walker, terrain, seconds, count, families, gait=True, commands=names),
    )


def stress_path(
    path: Path,
    episodes: int | None = None,
    families: Sequence[Family] | None = None,
    workers: int | None = None,
    tracking_seeds: int | None = None,
    commands: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The stress result of the policy at `path` and of the open-loop gait on the same episodes:
    {"path", "policy": ..., "open_loop": ...}; a steering policy's tracking on `tracking_seeds`
    seeds of each of `commands` (walker_jobs' defaults)."""
    path = Path(path)
    walker, policy_jobs, gait_jobs = walker_jobs(
        path, episodes, families or choose_families(None), tracking_seeds, commands
    )
    results: dict[Job, dict[str, Any]] = {}
    run_jobs([*policy_jobs, *gait_jobs], workers or default_workers(), results.__setitem__, desc=walker.label)
    gait = walker_of(str(path), True)
    return {
        "path": str(path),
        "policy": assemble(walker, policy_jobs, [results[j] for j in policy_jobs]),
        "open_loop": assemble(gait, gait_jobs, [results[j] for j in gait_jobs]),
    }


def _cell(value: float | None, digits: int = 3) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.{digits}g}"


def format_stress(result: dict[str, Any]) -> str:
    """The result as a table for people: per condition, the policy's return, normalized return,
    fall rate and speed, beside the open-loop gait's normalized return and fall rate; for a
    steering policy its tracking instead (format_stress_tracking)."""
    policy, gait = result["policy"], result["open_loop"]
    if "commands" in policy:
        return format_stress_tracking(result)
    seeds = policy["seeds"]
    lines = [
        f"{policy['policy']} ({result.get('path', '')}) in {policy['engine']} on {policy['terrain']} ground: "
        f"{len(seeds)} episodes of {policy['seconds']:g} s per condition, randomized, seeds {seeds[0]}-{seeds[-1]}",
        f"{'condition':46} {'return':>8} {'normalized':>10} {'falls':>6} {'speed':>7}   "
        f"{'gait: normalized':>16} {'falls':>6}",
    ]
    n = policy["nominal"]
    g = gait["nominal"]
    lines.append(
        f"{NOMINAL:46} {_cell(n['return_mean'], 4):>8} {'1':>10} {n['fall_rate']:>6.0%} "
        f"{_cell(n['mean_forward_velocity']):>7}   {'1':>16} {g['fall_rate']:>6.0%}"
    )
    for name, family in policy["families"].items():
        for p, q in zip(family["levels"], gait["families"][name]["levels"]):
            label = f"{family['label']}: {p['level']:g}"
            lines.append(
                f"{label:46} {_cell(p['return_mean'], 4):>8} {_cell(p['normalized_return']):>10} "
                f"{p['fall_rate']:>6.0%} {_cell(p['mean_forward_velocity']):>7}   "
                f"{_cell(q['normalized_return']):>16} {q['fall_rate']:>6.0%}"
            )
    return "\n".join(lines)


def format_stress_tracking(result: dict[str, Any]) -> str:
    """A steering policy's stress result as a table for people: per condition, its tracking error,
    normalized tracking error, drift, fall rate and return, beside the commanded gait's tracking
    error, normalized error and fall rate on the same seeds and commands."""
    policy, gait = result["policy"], result["open_loop"]
    seeds, commands = policy["seeds"], policy["commands"]
    lines = [
        f"{policy['policy']} ({result.get('path', '')}) in {policy['engine']} on {policy['terrain']} ground: "
        f"{len(commands)} named commands ({', '.join(commands)}) x {len(seeds)} seeds = "
        f"{len(commands) * len(seeds)} episodes of {policy['seconds']:g} s per condition, randomized, seeds "
        f"{seeds[0]}-{seeds[-1]}",
        f"tracking error m/s (after the settling time) and over the nominal's (normalized: above 1 is worse), "
        f"beside the {gait['policy']} on the same seeds and commands",
        f"{'condition':46} {'error':>7} {'normalized':>10} {'drift m':>8} {'falls':>6} {'return':>8}   "
        f"{'gait: error':>11} {'normalized':>10} {'falls':>6}",
    ]

    def row(label: str, p: dict[str, Any], q: dict[str, Any], nominal: bool = False) -> str:
        t, u = p["tracking"], q["tracking"]
        mine = "1" if nominal else _cell(t["normalized_error"])
        theirs = "1" if nominal else _cell(u["normalized_error"])
        return (
            f"{label:46} {_cell(t['error']):>7} {mine:>10} {_cell(t['drift']):>8} {p['fall_rate']:>6.0%} "
            f"{_cell(p['return_mean'], 4):>8}   {_cell(u['error']):>11} {theirs:>10} {q['fall_rate']:>6.0%}"
        )

    lines.append(row(NOMINAL, policy["nominal"], gait["nominal"], nominal=True))
    for name, family in policy["families"].items():
        for p, q in zip(family["levels"], gait["families"][name]["levels"]):
            lines.append(row(f"{family['label']}: {p['level']:g}", p, q))
    return "\n".join(lines)
