"""Command tracking (issue "Walk where it is told"): how well a policy, or the commanded open-loop
gait, walks where it is told, on a fixed, named set of commands and held-out seeds.

Each command of TRACKING_COMMANDS is held for a whole episode (`reset(options={"command": ...})`,
the path training's resampled commands take too) on each seed of spotbench.seeds.TRACKING; the
policy and the gait meet the same ground, physics draws and sensor noise per seed, so their
errors pair. Per episode, after SETTLE_S (the gait's start-up and the command's slew):

- the RMS error of the body-frame forward and lateral velocity and of the yaw rate, each
  averaged over the last gait period (0.5 s) first: a trot's body speed ripples within every
  stride by as much as a slow command (the open-loop gait's instantaneous vx swings by about
  +-0.1 m/s at 0.1 m/s), which no policy of this gait can remove and no operator sees, so the
  error measured is that of the walk, not of the stride;
- the tracking error, one number in m/s: the planar velocity error's RMS plus the yaw-rate
  error's RMS times FOOT_RADIUS, the distance from the body centre to a standing foot, i.e. the
  speed error a yaw-rate error makes where the robot meets the ground;
- the drift after the whole episode (10 s): the distance from where the command, integrated from
  the start pose, would have put the body, and the heading error;
- the fall, and the walked path (x, y, yaw every PATH_STRIDE steps) for the report's figure.

A policy *tracks* (the steering meaning of "learns", DESIGN.md): its tracking error, averaged
over the commands per seed, is below the commanded gait's on the same seeds by more than twice
the standard error of the paired difference, with no more falls than the gait.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.envs.config import EnvConfig, env_config_for, run_engine
from spotbench.envs.rollout import Policy, open_loop_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.fileio import read_json, write_json
from spotbench.gait.steer import NEUTRAL_FEET_XY
from spotbench.scenarios import is_steering
from spotbench.seeds import TRACKING, block
from spotbench.steering import (
    OPEN_LOOP_LABEL,
    PATH_STRIDE,
    SETTLE_S,
    TRACKING_COMMANDS,
    TRACKING_SEEDS,
    TrackingComparison,
    TrackingEpisode,
    commanded_pose,
    compare_errors,
    seed_means,
    tracking_path,
    wrap_angle,
)

FOOT_RADIUS = float(np.mean([math.hypot(x, y) for x, y in NEUTRAL_FEET_XY]))
"""Mean distance (m) from the body centre to a standing foot in the ground plane."""


def track_episode(env: SpotMicroEnv, policy: Policy, name: str, command: Sequence[float], seed: int) -> TrackingEpisode:
    """Hold `command` for one episode on `seed` under `policy`."""
    cmd = tuple(float(v) for v in command)
    obs, info = env.reset(seed=seed, options={"command": cmd})
    m = info["metrics"]
    start = (m["x"], m["y"], m["yaw"])
    path = [[m["x"], m["y"], m["yaw"]]]
    settle = int(round(SETTLE_S / env.dt))
    window: deque[tuple[float, float, float]] = deque(maxlen=max(1, int(round(env.config.gait.period / env.dt))))
    errors: list[np.ndarray] = []
    achieved: list[tuple[float, float, float]] = []
    steps, fell = 0, False
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        m = info["metrics"]
        window.append((m["vx"], m["vy"], m["wz"]))
        if steps > settle:
            errors.append(np.mean(window, axis=0) - np.array(cmd))
            achieved.append((m["vx"], m["vy"], m["wz"]))
        if steps % PATH_STRIDE == 0:
            path.append([m["x"], m["y"], m["yaw"]])
        if terminated or truncated:
            fell = bool(info["fell"])
            break
    e = np.array(errors) if errors else np.full((1, 3), np.nan)
    a = np.array(achieved) if achieved else np.full((1, 3), np.nan)
    rms = np.sqrt(np.mean(e**2, axis=0))
    goal = commanded_pose(cmd, steps * env.dt, start)
    return TrackingEpisode(
        command_name=name,
        command=cmd,  # type: ignore[arg-type]
        seed=seed,
        rms_vx=float(rms[0]),
        rms_vy=float(rms[1]),
        rms_wz=float(rms[2]),
        error=float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)) + FOOT_RADIUS * rms[2]),
        mean_vx=float(a[:, 0].mean()),
        mean_vy=float(a[:, 1].mean()),
        mean_wz=float(a[:, 2].mean()),
        drift=float(math.hypot(m["x"] - goal[0], m["y"] - goal[1])),
        heading_drift=wrap_angle(m["yaw"] - goal[2]),
        fall=fell,
        survival_time=steps * env.dt,
        path=[[round(v, 4) for v in p] for p in path],
    )


def evaluate_tracking(
    env: SpotMicroEnv,
    policy: Policy,
    seeds: Sequence[int],
    commands: Mapping[str, Sequence[float]] = TRACKING_COMMANDS,
) -> list[TrackingEpisode]:
    """Every command on every seed (commands outer, seeds inner)."""
    return [track_episode(env, policy, name, cmd, s) for name, cmd in commands.items() for s in seeds]


def per_seed_error(episodes: Sequence[TrackingEpisode]) -> dict[int, float]:
    """Each seed's tracking error averaged over the commands."""
    return seed_means([(e.seed, e.error) for e in episodes])


def summarize_tracking(episodes: Sequence[TrackingEpisode]) -> dict[str, Any]:
    """Per command: mean achieved velocities, RMS errors, tracking error, drift and falls; overall:
    the mean tracking error (over commands and seeds) and the falls."""
    per_command: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(e.command_name for e in episodes):
        group = [e for e in episodes if e.command_name == name]
        per_command[name] = {
            "command": list(group[0].command),
            "episodes": len(group),
            **{
                key: float(np.mean([getattr(e, key) for e in group]))
                for key in (
                    "mean_vx",
                    "mean_vy",
                    "mean_wz",
                    "rms_vx",
                    "rms_vy",
                    "rms_wz",
                    "error",
                    "drift",
                    "heading_drift",
                )
            },
            "abs_heading_drift": float(np.mean([abs(e.heading_drift) for e in group])),
            "falls": int(sum(e.fall for e in group)),
        }
    return {
        "episodes": len(episodes),
        "error": float(np.mean([e.error for e in episodes])),
        "drift": float(np.mean([e.drift for e in episodes])),
        "falls": int(sum(e.fall for e in episodes)),
        "commands": per_command,
    }


def compare_tracking(policy: Sequence[TrackingEpisode], gait: Sequence[TrackingEpisode]) -> TrackingComparison:
    """Pair the per-seed errors of a policy and the gait (the same seeds and commands)."""
    return compare_errors(
        per_seed_error(policy), per_seed_error(gait), sum(e.fall for e in policy), sum(e.fall for e in gait)
    )


def write_tracking(
    policy: Policy, config: EnvConfig, path: Path, label: str, seeds: Sequence[int], scenario: str
) -> Path:
    """Evaluate `policy`'s tracking in an environment of `config` on `seeds` and write its episodes
    and summary to `path`."""
    env = SpotMicroEnv(config=config)
    try:
        episodes = evaluate_tracking(env, policy, seeds)
    finally:
        env.close()
    write_json(
        path,
        {
            "policy": label,
            "scenario": scenario,
            "randomize": config.randomize,
            "engine": config.engine,
            "horizon": config.horizon,
            "settle_s": SETTLE_S,
            "seeds": list(seeds),
            "summary": summarize_tracking(episodes),
            "episodes": [e.as_dict() for e in episodes],
        },
    )
    return path


def track_run(run_dir: Path, seeds: int = TRACKING_SEEDS, randomize: bool = True) -> Path:
    """A finished steering run's final policy (its SB3 model) on the named commands, in its own
    scenario and engine; a one-line error for a run that takes no command."""
    from spotbench.evaluate.evaluator import RUN_CONFIG_KEYS
    from spotbench.train.policies import load_policy

    run_dir = Path(run_dir)
    config_path = run_dir / "config.json"
    record = read_json(config_path, keys=RUN_CONFIG_KEYS, what="a training run's config.json")
    scenario = str(record["scenario"])
    if not is_steering(scenario):
        raise UsageError(f"{run_dir} was trained in {scenario}, which asks for no command: nothing to track")
    config = env_config_for(scenario, int(record["env"]["horizon"]), engine=run_engine(record, config_path))
    config = replace(config, randomize=randomize)
    label = f"{record['algo']} seed {record['seed']}"
    path = tracking_path(run_dir, scenario, randomize)
    return write_tracking(load_policy(run_dir), config, path, label, block(TRACKING, seeds), scenario)


def track_open_loop(
    out_dir: Path, scenario: str, horizon: int, engine: str, seeds: int = TRACKING_SEEDS, randomize: bool = True
) -> Path:
    """The commanded open-loop gait (zero action), the reference every steering policy is paired with."""
    config = replace(env_config_for(scenario, horizon, engine=engine), randomize=randomize)
    path = tracking_path(out_dir, scenario, randomize)
    return write_tracking(open_loop_policy(), config, path, OPEN_LOOP_LABEL, block(TRACKING, seeds), scenario)


def print_tracking(path: Path, gait_path: Path | None = None) -> None:
    """A tracking file as a table, per command: achieved against commanded, errors, drift, falls;
    with `gait_path` (the commanded gait on the same seeds) each command's gait error beside, and
    whether the policy tracks."""
    data = read_json(path, what="a tracking evaluation")
    gait = read_json(gait_path, what="a tracking evaluation") if gait_path is not None else None
    s = data["summary"]
    print(
        f"{data['policy']} in {data['scenario']} ({'randomized' if data['randomize'] else 'nominal'}, "
        f"{data['engine']}): {len(data['seeds'])} seeds per command, errors after {data['settle_s']:g} s -> {path}"
    )
    print(
        f"{'command':13} {'commanded vx,vy,wz':>20} {'achieved vx,vy,wz':>22} {'error m/s':>10} "
        + (f"{'gait':>8} " if gait else "")
        + f"{'drift m':>8} {'falls':>5}"
    )
    names = [n for n in TRACKING_COMMANDS if n in s["commands"]] + [
        n for n in s["commands"] if n not in TRACKING_COMMANDS
    ]
    for name in names:  # in the protocol's order (the JSON's keys are sorted)
        c = s["commands"][name]
        commanded = ",".join(f"{v:g}" for v in c["command"])
        achieved = f"{c['mean_vx']:+.3f},{c['mean_vy']:+.3f},{c['mean_wz']:+.2f}"
        beside = f"{gait['summary']['commands'][name]['error']:8.4f} " if gait else ""
        print(f"{name:13} {commanded:>20} {achieved:>22} {c['error']:10.4f} {beside}{c['drift']:8.2f} {c['falls']:5d}")
    print(f"all commands: tracking error {s['error']:.4f} m/s, drift {s['drift']:.2f} m, falls {s['falls']}")
    if gait is not None:
        mine = [TrackingEpisode(**e) for e in data["episodes"]]
        theirs = [TrackingEpisode(**e) for e in gait["episodes"]]
        c = compare_tracking(mine, theirs)
        print(
            f"against the commanded open-loop gait ({c.gait_error:.4f} m/s) on the same seeds: "
            f"better by {c.gain:+.4f} m/s (2 SE {2 * c.gain_se:.4f}), falls {c.policy_falls} against "
            f"{c.gait_falls}: {'tracks' if c.tracks else 'does not track better than the gait'}"
        )


def track_run_and_gait(run_dir: Path, seeds: int = TRACKING_SEEDS, randomize: bool = True) -> tuple[Path, Path]:
    """`spotbench evaluate` of a steering run: its tracking (track_run), and the commanded gait's on
    the same seeds and in the same environment, the reference print_tracking pairs it with, in
    RUN/eval/open-loop/."""
    path = track_run(run_dir, seeds, randomize)
    data = read_json(path, what="a tracking evaluation")
    config = replace(env_config_for(data["scenario"], int(data["horizon"]), engine=data["engine"]), randomize=randomize)
    gait = Path(run_dir) / "eval" / "open-loop" / path.name
    write_tracking(open_loop_policy(), config, gait, OPEN_LOOP_LABEL, data["seeds"], data["scenario"])
    return path, gait
