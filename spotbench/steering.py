"""The steering evaluation's protocol (issue 41), at the bottom layer so that the study's plan,
its dry run and the report (which load neither PyBullet nor torch) share it with
spotbench.evaluate.tracking, which runs it: the named commands, the seeds per command, the
settling time, where a tracking evaluation is written, the commanded pose, and the paired test
that says whether a policy *tracks* (its per-seed tracking error below the commanded gait's by
more than twice the standard error of the paired difference, with no more falls).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.pairing import paired_difference

TRACKING_COMMANDS: dict[str, tuple[float, float, float]] = {
    "forward-slow": (0.10, 0.0, 0.0),
    "forward-fast": (0.25, 0.0, 0.0),
    "backward": (-0.10, 0.0, 0.0),
    "left": (0.0, 0.10, 0.0),
    "right": (0.0, -0.10, 0.0),
    "turn-left": (0.0, 0.0, 0.6),
    "turn-right": (0.0, 0.0, -0.6),
    "arc-left": (0.15, 0.0, 0.4),
    "arc-right": (0.15, 0.0, -0.4),
    "stop": (0.0, 0.0, 0.0),
}
"""The named commands (vx m/s, vy m/s, wz rad/s) every steering policy is judged on: forward slow
and fast, backwards, sideways both ways, turning in place both ways, arcs both ways, and stop;
each inside the training ranges (spotbench.envs.config.CommandConfig; tests/test_tracking.py checks it)."""
OPEN_LOOP_LABEL = "commanded open-loop gait"
"""How tracking files and the report name the reference every steering policy is paired with."""
SETTLE_S = 2.0
"""Seconds before errors count: the gait's stride ramp and the command's slew take under 1.5 s."""
TRACKING_SEEDS = 8
"""Held-out seeds per command (spotbench.seeds.TRACKING): 80 episodes of 10 s per policy. The
per-seed errors of a policy and the gait pair; 8 pairs give the paired test 7 degrees of freedom."""
PATH_STRIDE = 10
"""Control steps between recorded path points: 5 points per second at 50 Hz."""


def tracking_path(folder: Path, scenario: str, randomize: bool = True) -> Path:
    """Where a run's (or the open-loop reference's) tracking evaluation is written:
    eval/tracking-<scenario>-<randomized|nominal>.json."""
    return Path(folder) / "eval" / f"tracking-{scenario}-{'randomized' if randomize else 'nominal'}.json"


def commanded_pose(command: Sequence[float], seconds: float, start: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(x, y, yaw) after holding body-frame `command` for `seconds` from `start`: a circular arc
    (a straight line when the yaw rate is zero)."""
    vx, vy, wz = (float(v) for v in command)
    x, y, yaw = (float(v) for v in start)
    if abs(wz) < 1e-9:
        dx, dy = vx * seconds, vy * seconds
    else:  # integral of R(yaw + wz t) (vx, vy) dt, from the start's frame
        s, c = math.sin(wz * seconds), math.cos(wz * seconds)
        dx, dy = (vx * s - vy * (1.0 - c)) / wz, (vx * (1.0 - c) + vy * s) / wz
    return np.array(
        [x + math.cos(yaw) * dx - math.sin(yaw) * dy, y + math.sin(yaw) * dx + math.cos(yaw) * dy, yaw + wz * seconds]
    )


def wrap_angle(angle: float) -> float:
    return float((angle + math.pi) % (2.0 * math.pi) - math.pi)


@dataclass(frozen=True)
class TrackingComparison:
    """A policy's tracking against the commanded gait's, paired on seeds."""

    seeds: int
    policy_error: float
    gait_error: float
    gain: float
    """Mean over seeds of the gait's error minus the policy's (m/s): positive is better tracking."""
    gain_se: float
    policy_falls: int
    gait_falls: int

    @property
    def tracks(self) -> bool:
        """Better than the gait by more than 2 SE, with no more falls."""
        return self.gain > 2.0 * self.gain_se and self.policy_falls <= self.gait_falls

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "tracks": self.tracks}


def seed_means(pairs: Sequence[tuple[int, float]]) -> dict[int, float]:
    """(seed, value) pairs averaged per seed, in seed order: a seed's tracking error is its mean
    over the commands."""
    by_seed: dict[int, list[float]] = {}
    for seed, value in pairs:
        by_seed.setdefault(int(seed), []).append(float(value))
    return {seed: float(np.mean(v)) for seed, v in sorted(by_seed.items())}


def compare_errors(
    policy: Mapping[int, float], gait: Mapping[int, float], policy_falls: int, gait_falls: int
) -> TrackingComparison:
    """Pair a policy's per-seed tracking errors with the gait's on the same seeds; ValueError when
    the seeds differ."""
    if policy.keys() != gait.keys():
        raise ValueError(f"the policy's seeds {sorted(policy)} are not the gait's {sorted(gait)}")
    seeds = sorted(policy)
    gain, se = paired_difference([gait[s] for s in seeds], [policy[s] for s in seeds])
    return TrackingComparison(
        seeds=len(seeds),
        policy_error=float(np.mean([policy[s] for s in seeds])),
        gait_error=float(np.mean([gait[s] for s in seeds])),
        gain=gain,
        gain_se=se,
        policy_falls=int(policy_falls),
        gait_falls=int(gait_falls),
    )


@dataclass
class TrackingEpisode:
    """One episode under one held command, as spotbench.evaluate.tracking measures it and the
    report reads it back."""

    command_name: str
    command: tuple[float, float, float]
    seed: int
    rms_vx: float
    rms_vy: float
    rms_wz: float
    error: float
    """Planar velocity RMS error + FOOT_RADIUS x yaw-rate RMS error (m/s)."""
    mean_vx: float
    mean_vy: float
    mean_wz: float
    """Achieved means over the settled steps."""
    drift: float
    """Distance (m) from the commanded pose at the end of the episode."""
    heading_drift: float
    """Heading error (rad, wrapped to [-pi, pi]) at the end of the episode."""
    fall: bool
    survival_time: float
    path: list[list[float]] = field(default_factory=list)
    """[x, y, yaw] every PATH_STRIDE steps, from the start pose."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
