"""`spotbench deploy-check DIR [--episodes N]`: the exported controller walks the simulated robot
the way it would walk the real one, beside the original run's policy on the same seeds.

The controller gets what a robot's sensors read (the IMU and contact parts of the simulator's
observation; it makes the leg phases with its own gait clock) and puts out joint targets; the
simulator is stepped with its action. Checked at every step: the joint targets the simulator's
servos received equal the controller's, and the run's own policy (Stable-Baselines3) takes the
controller's action on the controller's observation. Then the run's policy is evaluated alone on
the same seeds (those of `spotbench evaluate`) and both episodes' return and distance are printed
side by side, with the step at which the two trajectories part.

Why they part: numpy in float64 and torch in float32 give actions ~1e-7 apart, and the simulated
robot (servo deadband, contacts) grows such a difference tenfold about every 10 control steps, so
episodes longer than a few seconds end differently. Agreement is therefore judged per step (the
policy) and, for whole episodes, on the mean over episodes within two standard errors of the
paired difference (or 1e-3 relative where the episodes are identical).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spotbench.deploy.controller import Controller
from spotbench.envs.config import env_config_for
from spotbench.envs.rollout import Policy, run_episode
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.seeds import STUDY, block
from spotbench.train.policies import load_policy
from spotbench.train.rundir import read_json

ACTION_TOLERANCE = 1e-5
TARGET_TOLERANCE = 1e-6
"""rad: the controller's joint targets against those the simulator's servos received."""
RELATIVE_TOLERANCE = 1e-3
PART_THRESHOLD = 1e-3
"""Observations further apart than this (any value) mark where two trajectories part."""


class _Recorder:
    """A policy that records the observations it was given."""

    def __init__(self, policy: Policy) -> None:
        self.policy, self.seen = policy, []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(obs))
        return self.policy(obs)


class _SimulatedRobot:
    """The controller as the simulator's policy, fed only what the robot's sensors read; checks
    each step's joint targets against the simulator's servos and its action against `reference`."""

    def __init__(self, controller: Controller, env: SpotMicroEnv, reference: Policy) -> None:
        self.controller, self.env, self.reference = controller, env, reference
        self.expected: np.ndarray | None = None
        self.max_target_error = self.max_action_error = 0.0
        self.steps = 0

    def start(self) -> None:
        self.controller.reset()
        self.expected = None

    def check(self) -> None:
        """The targets the servos got in the last step (the servo delay is shorter than a
        control period, so they have arrived) against the controller's."""
        if self.expected is not None:
            self.max_target_error = max(
                self.max_target_error, float(np.abs(self.env.world.servos.target - self.expected).max())
            )
            self.steps += 1

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.check()
        c = self.controller
        own = c.observation(**c.readings(obs))
        self.expected = c.step(own)
        self.max_action_error = max(self.max_action_error, float(np.abs(c.last_action - self.reference(own)).max()))
        return c.last_action


def _parts_at(a: list[np.ndarray], b: list[np.ndarray]) -> int | None:
    """First step at which two recorded trajectories differ by more than PART_THRESHOLD."""
    for step, (x, y) in enumerate(zip(a, b)):
        if np.abs(x - y).max() > PART_THRESHOLD:
            return step
    return None if len(a) == len(b) else min(len(a), len(b))


def _means_agree(export: list[float], original: list[float]) -> bool:
    d = np.array(export) - np.array(original)
    se = float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else 0.0
    return abs(float(d.mean())) <= max(2.0 * se, RELATIVE_TOLERANCE * max(1.0, abs(float(np.mean(original)))))


def deploy_check(export_dir: Path, episodes: int = 3, run_dir: Path | None = None) -> dict[str, Any]:
    """Per seed: return, distance and where the trajectories part, for the export and the run;
    the per-step errors; whether they agree (and why not)."""
    if episodes < 1:
        raise UsageError(f"episodes must be positive, got {episodes}")
    controller = Controller.load(export_dir)
    run_dir = Path(run_dir or controller.spec["source"]["run"])
    if not (run_dir / "config.json").is_file():
        raise UsageError(f"the original run {run_dir} is not here: pass its directory with --run")
    config = read_json(run_dir / "config.json")
    env_config = env_config_for(config["scenario"], config["env"]["horizon"])
    if env_config.control_dt != controller.control_dt:
        raise UsageError(
            f"{run_dir} runs at {env_config.control_dt} s per step, "
            f"the export at {controller.control_dt}: not the same policy"
        )
    seeds = block(STUDY, episodes)
    policy = load_policy(run_dir)
    env = SpotMicroEnv(config=env_config)
    robot = _SimulatedRobot(controller, env, policy)
    export_rows, original_rows = [], []
    try:
        for seed in seeds:
            robot.start()
            mine = _Recorder(robot)
            e = run_episode(env, mine, seed=seed)
            robot.check()
            theirs = _Recorder(policy)
            o = run_episode(env, theirs, seed=seed)
            export_rows.append(
                {
                    "return": e.episode_return,
                    "distance": e.distance,
                    "steps": e.steps,
                    "parts_at": _parts_at(mine.seen, theirs.seen),
                }
            )
            original_rows.append({"return": o.episode_return, "distance": o.distance, "steps": o.steps})
    finally:
        env.close()
    result: dict[str, Any] = {
        "run": str(run_dir),
        "scenario": config["scenario"],
        "horizon": env_config.horizon,
        "seeds": seeds,
        "export": export_rows,
        "original": original_rows,
        "max_action_error": robot.max_action_error,
        "max_target_error": robot.max_target_error,
        "steps": robot.steps,
    }
    for key in ("return", "distance"):
        mine_, theirs_ = [r[key] for r in export_rows], [r[key] for r in original_rows]
        result[f"{key}_mean"] = (float(np.mean(mine_)), float(np.mean(theirs_)))
        result[f"{key}_agree"] = _means_agree(mine_, theirs_)
    reasons = []
    if robot.max_action_error > ACTION_TOLERANCE:
        reasons.append(f"actions differ by up to {robot.max_action_error:.2g} (> {ACTION_TOLERANCE})")
    if robot.max_target_error > TARGET_TOLERANCE:
        reasons.append(
            f"joint targets differ from the simulator's by up to {robot.max_target_error:.2g} rad "
            f"(> {TARGET_TOLERANCE})"
        )
    for key in ("return", "distance"):
        if not result[f"{key}_agree"]:
            reasons.append(
                f"mean {key} {result[f'{key}_mean'][0]:.4g} against {result[f'{key}_mean'][1]:.4g}, "
                "beyond two standard errors of the paired difference"
            )
    result["agree"], result["reason"] = not reasons, "; ".join(reasons)
    return result
