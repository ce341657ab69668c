"""Deterministic episodes and the paper's metrics (section 4.4), shared by `walk`, the training
curves and `evaluate`, so every number in a table is computed one way."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from spotbench.envs.config import reward_term_names
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.robot import spec

Policy = Callable[[np.ndarray], np.ndarray]
"""Observation -> action; deterministic for evaluation."""

GRAVITY = spec.GRAVITY


def open_loop_policy(action_dim: int = 14) -> Policy:
    """The built-in reference: the zero action, i.e. the nominal Bezier trot."""
    zero = np.zeros(action_dim, dtype=np.float32)
    return lambda obs: zero


@dataclass
class EpisodeMetrics:
    """One episode's metrics. Means are per control step unless stated."""

    episode_return: float
    mean_forward_velocity: float
    """Distance along +x over survival time (m/s)."""
    distance: float
    energy: float
    """The paper's energy: mean sum of squared actions (Sum u^2) per step."""
    mech_energy: float
    """Mechanical energy the servos delivered, Sum |tau * qd| dt (J)."""
    cost_of_transport: float
    """mech_energy / (m g distance); inf when the robot made no progress."""
    smoothness: float
    """Mean Sum qdd^2 per step (rad^2/s^4): lower is smoother."""
    posture: float
    """Mean |roll| + |pitch| (rad)."""
    slip: float
    """Mean horizontal speed of feet in ground contact (m/s per stance foot)."""
    fall: bool
    survival_time: float
    steps: int
    reward_terms: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


def run_episode(
    env: SpotMicroEnv,
    policy: Policy,
    seed: int | None = None,
    frames: list | None = None,
    options: dict[str, Any] | None = None,
    on_step: Callable[[dict], None] | None = None,
) -> EpisodeMetrics:
    """Run one episode to termination or truncation. With `frames`, rendered images are appended
    (env must have render_mode='rgb_array'); `options` go to reset (e.g. a fixed command);
    `on_step` sees every step's info (e.g. to average the achieved velocity of a command)."""
    obs, _ = env.reset(seed=seed, options=options)
    terms = dict.fromkeys(reward_term_names(env.config), 0.0)
    total = acc = energy = posture = slip = work = 0.0
    stance = 0
    steps = 0
    fell = False
    info: dict = {}
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        total += reward
        m = info["metrics"]
        for k, v in info["reward_terms"].items():
            terms[k] += v
        acc += m["joint_acc_sq"]
        energy += m["action_sq"]
        posture += abs(m["roll"]) + abs(m["pitch"])
        slip += m["slip_speed"]
        stance += m["stance_feet"]
        work += m["mech_power"] * env.dt
        if frames is not None:
            frames.append(env.render())
        if on_step is not None:
            on_step(info)
        if terminated or truncated:
            fell = bool(info["fell"])
            break
    distance = float(info["metrics"]["distance"])
    survival = steps * env.dt
    mass = sum(env.physics_params()["link_masses"].values())
    return EpisodeMetrics(
        episode_return=total,
        mean_forward_velocity=distance / survival,
        distance=distance,
        energy=energy / steps,
        mech_energy=work,
        cost_of_transport=work / (mass * GRAVITY * distance) if distance > 1e-6 else float("inf"),
        smoothness=acc / steps,
        posture=posture / steps,
        slip=slip / stance if stance else 0.0,
        fall=fell,
        survival_time=survival,
        steps=steps,
        reward_terms=terms,
    )


def evaluate_policy(env: SpotMicroEnv, policy: Policy, seeds: list[int]) -> list[EpisodeMetrics]:
    """One deterministic episode per seed (the seed fixes terrain, physics draw and noise)."""
    return [run_episode(env, policy, seed=s) for s in seeds]


def summarize(episodes: list[EpisodeMetrics]) -> dict[str, float]:
    """Means over episodes (fall as a rate), the return's std too."""
    returns = np.array([e.episode_return for e in episodes])
    out = {
        "episodes": len(episodes),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "fall_rate": float(np.mean([e.fall for e in episodes])),
    }
    for key in (
        "mean_forward_velocity",
        "distance",
        "energy",
        "mech_energy",
        "cost_of_transport",
        "smoothness",
        "posture",
        "slip",
        "survival_time",
    ):
        out[key] = float(np.mean([getattr(e, key) for e in episodes]))
    return out
