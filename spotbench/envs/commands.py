"""Which velocity command a commands-on environment asks for, and when (issue 41): the command is
an input like the sensors, drawn from a generator of its own so that turning commands on changes
nothing else of an episode (its terrain, physics draw and sensor noise are the commands-off
episode's for the same seed), and the achieved body velocity that tracking is scored on."""

from __future__ import annotations

import math

import numpy as np

from spotbench.envs.config import CommandConfig
from spotbench.gait.command import Command
from spotbench.gait.steer import CommandLimits
from spotbench.sim.state import RobotState

COMMAND_STREAM = 0xC0AA4D
"""Mixed with the episode's seed into the commands' own generator (like PERTURBATION_STREAM)."""


def sample_command(config: CommandConfig, limits: CommandLimits, rng: np.random.Generator) -> Command:
    """One command: zero with stand_probability, a pure turn in place with turn_probability, else
    uniform in the ranges; scaled into the gait's limits (a corner of the ranges may ask one foot
    for more than the box allows). Always four draws, whatever the kind, so that one kind's draw
    never shifts the next command's."""
    kind, vx, vy, wz = (
        rng.random(),
        rng.uniform(*config.vx_range),
        rng.uniform(*config.vy_range),
        rng.uniform(*config.wz_range),
    )
    if kind < config.stand_probability:
        return Command()
    if kind < config.stand_probability + config.turn_probability:
        return Command(0.0, 0.0, float(wz))
    return limits.saturate(Command(float(vx), float(vy), float(wz)))


class CommandSchedule:
    """The episode's commands: a fixed one (reset's options, set_command), or drawn at reset and
    every resample_interval seconds after."""

    def __init__(self, config: CommandConfig, limits: CommandLimits, control_dt: float) -> None:
        self.config = config
        self.limits = limits
        interval = config.resample_interval
        self.interval_steps = None if interval is None else max(1, int(round(interval / control_dt)))
        """Control steps between draws (None: one per episode)."""
        self._rng = np.random.default_rng()
        self._steps = 0
        self._resampling = True
        self.command = Command()

    def reset(self, seed: int | None, fixed: Command | None = None) -> Command:
        """The episode's first command: `fixed` (held all episode) or a draw; a seed restarts the
        commands' own generator (COMMAND_STREAM, seed), as the environment's seed does its own."""
        if seed is not None:
            self._rng = np.random.default_rng((COMMAND_STREAM, seed))
        self._steps = 0
        self._resampling = fixed is None
        self.command = fixed if fixed is not None else sample_command(self.config, self.limits, self._rng)
        return self.command

    def hold(self, command: Command) -> None:
        """`command` from now until the next reset, without resampling."""
        self.command, self._resampling = command, False

    def after_step(self) -> bool:
        """Count a control step; draw the next command when one is due. True when it changed."""
        self._steps += 1
        if not self._resampling or self.interval_steps is None or self._steps % self.interval_steps:
            return False
        self.command = sample_command(self.config, self.limits, self._rng)
        return True


def body_velocity(state: RobotState) -> tuple[float, float, float]:
    """The base's true planar velocity in its heading frame (world velocity rotated by minus the
    yaw: forward and leftward in the ground plane, m/s) and its yaw rate (the world angular
    velocity's vertical component, rad/s)."""
    r = state.rotation
    yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    c, s = math.cos(yaw), math.sin(yaw)
    vx, vy = float(state.linear_velocity[0]), float(state.linear_velocity[1])
    return c * vx + s * vy, -s * vx + c * vy, float(state.angular_velocity[2])


def command_metrics(state: RobotState, command: Command) -> dict[str, float]:
    """What info["metrics"] gains with commands on (envs.config.COMMAND_METRICS)."""
    vx, vy, wz = body_velocity(state)
    r = state.rotation
    return {
        "x": float(state.position[0]),
        "y": float(state.position[1]),
        "yaw": math.atan2(float(r[1, 0]), float(r[0, 0])),
        "vx": vx,
        "vy": vy,
        "wz": wz,
        "vx_error": vx - command.vx,
        "vy_error": vy - command.vy,
        "wz_error": wz - command.wz,
        "command_vx": command.vx,
        "command_vy": command.vy,
        "command_wz": command.wz,
    }
