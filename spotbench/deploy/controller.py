"""The robot-side controller: an exported policy, the Bezier gait and the leg IK at the control
rate, from sensor readings to joint targets to servo pulse widths.

    c = Controller.load("export/")          # controller.json, arrays.npz, servos.json
    q = c.reset()                           # gait clock to its start; the pose to stand in first
    obs = c.observation(imu=..., contacts=...)   # sensor readings + the controller's gait phases
    q = c.step(obs)                         # (12,) joint targets (rad), gait advanced by control_dt
    us = c.pulse_widths(q)                  # (12,) servo pulses (µs), inside the calibrated limits

A steering export (trained with commands, issue 41) also takes a body-velocity command beside the
sensors: `c.set_command((vx, vy, wz))` before `observation`, clipped to the trained ranges
(controller.json's observation segment "command"; `c.clipped_commands` counts the clipped ones);
the observation then carries it, and `step` steers the gait to the command its observation holds,
as the simulator does. An export without commands takes none and acts exactly as before.

The gait and IK are spotbench.gait and spotbench.robot themselves, not a copy: the robot runs the
very code the policy was trained with, built from the GaitConfig stored at export time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.deploy.bundle import CALIBRATION_FILE, SPEC_FILE, ExportError, read_export
from spotbench.deploy.calibration import JOINT_NAMES, Calibration
from spotbench.deploy.policy import MlpPolicy
from spotbench.gait.action_filter import ActionFilter
from spotbench.gait.bezier import ACTION_DIM, BezierGait, GaitConfig
from spotbench.gait.command import Command
from spotbench.robot import spec as robot
from spotbench.robot.kinematics import legs_ik

CLIP_TOLERANCE = 1e-6
"""A command further than this outside the trained ranges counts as clipped: float32 rounding of a
command at a range's edge (float32(0.3) > 0.3, as an observation carries it) is not a clip."""
OWN_SOURCES = ("gait", "command")
"""Observation segments the controller fills itself: its gait's values, and the command it was given."""


def robot_parameters() -> dict[str, Any]:
    """The geometry and limits the IK and the policy depend on, as stored in controller.json."""
    return {
        "hip_x": robot.HIP_X,
        "hip_y": robot.HIP_Y,
        "shoulder_offset": robot.SHOULDER_OFFSET,
        "upper_leg": robot.UPPER_LEG,
        "lower_leg": robot.LOWER_LEG,
        "stand_foot_height": robot.STAND_FOOT_HEIGHT,
        "joint_names": list(JOINT_NAMES),
        "joint_lower": robot.JOINT_LIMITS_LOWER.tolist(),
        "joint_upper": robot.JOINT_LIMITS_UPPER.tolist(),
    }


def gait_config(values: dict[str, Any]) -> GaitConfig:
    """A GaitConfig from its exported fields (dataclasses.asdict, lists for tuples). A field this
    spotbench does not know is refused: it would change the gait silently; a field the export
    lacks (an older export) takes its default."""
    known = {f.name for f in fields(GaitConfig)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ExportError(
            f"{SPEC_FILE}: gait parameters {unknown} are unknown to this spotbench; "
            "export and robot need the same version"
        )
    kwargs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    try:
        return GaitConfig(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ExportError(f"{SPEC_FILE}: bad gait parameters: {exc}") from None


def _check_robot(exported: dict[str, Any]) -> None:
    """Refuse an export made for other geometry or limits (JSON round-trips floats exactly)."""
    for key, value in robot_parameters().items():
        if exported.get(key) != value:
            raise ExportError(
                f"{SPEC_FILE}: exported for {key}={exported.get(key)}, but this spotbench.robot has {value}: "
                "the policy was trained for another robot"
            )


class Controller:
    """Policy + gait + IK at the control rate, and the servo calibration."""

    def __init__(self, spec: dict[str, Any], policy: MlpPolicy, calibration: Calibration) -> None:
        try:
            _check_robot(spec["robot"])
            self.spec = spec
            self.control_dt = float(spec["control_dt"])
            self.gait = BezierGait(gait_config(spec["gait"]))
            self.action_filter = ActionFilter(self.gait.config.action_filter_hz, self.control_dt, ACTION_DIM)
            self._applied = np.zeros(ACTION_DIM)
            """The last action that reached the gait (the last_action observation segment)."""
            layout = spec["observation"]
            self._segments = [(s["name"], len(s["values"]), s["source"]) for s in layout["segments"]]
            self._low = np.array(layout["low"], dtype=np.float32)
            self._high = np.array(layout["high"], dtype=np.float32)
            action_dim = int(spec["action"]["dim"])
        except (KeyError, TypeError, AttributeError) as exc:
            raise ExportError(f"{SPEC_FILE} is incomplete or malformed: {type(exc).__name__} {exc}") from None
        self.observation_dim = sum(size for _, size, _ in self._segments)
        own = {name for name, _, source in self._segments if source in OWN_SOURCES}
        if own - set(self._gait_values()):
            raise ExportError(
                f"{SPEC_FILE}: observation values {sorted(own - set(self._gait_values()))} "
                "would come from the controller, which cannot make them"
            )
        if not (self.observation_dim == policy.observation_dim == self._low.size == self._high.size):
            raise ExportError(
                f"{SPEC_FILE}: the observation layout has {self.observation_dim} values, "
                f"the policy reads {policy.observation_dim}"
            )
        if action_dim != ACTION_DIM or policy.low.size != ACTION_DIM:
            raise ExportError(
                f"{SPEC_FILE}: the policy gives {policy.low.size} action values, the gait takes {ACTION_DIM}"
            )
        self.policy = policy
        self.calibration = calibration
        self._lower = np.array(spec["robot"]["joint_lower"])
        self._upper = np.array(spec["robot"]["joint_upper"])
        self.last_action = np.zeros(ACTION_DIM)
        self._command_slice, self.command_ranges = _command_segment(layout)
        self.command = Command()
        """The command in force (after clipping to the trained ranges)."""
        self.clipped_commands = 0
        """How many commands given so far lay outside the trained ranges and were clipped to them."""

    @property
    def takes_command(self) -> bool:
        """Whether the policy was trained to follow a velocity command (a steering export)."""
        return self._command_slice is not None

    def set_command(self, command: Command | tuple[float, float, float] | np.ndarray) -> Command:
        """Steer to `command` (vx m/s forward, vy m/s left, wz rad/s counter-clockwise) from the next
        step: clipped to the trained ranges (counted in clipped_commands), put into the observation
        and given to the gait. Returns the command in force. ValueError for an export that takes no
        command, or a command that is not three finite numbers."""
        if self.command_ranges is None:
            raise ValueError("this export was trained without commands: its policy takes none")
        asked = Command.of([float(v) for v in np.asarray(command, dtype=float).reshape(-1)])
        low, high = (np.array(bound) for bound in zip(*self.command_ranges))
        clipped = Command(*np.clip(np.array(asked), low, high).tolist())
        if np.abs(np.subtract(clipped, asked)).max() > CLIP_TOLERANCE:
            self.clipped_commands += 1
        self.command = clipped
        self.gait.set_command(clipped)
        return clipped

    @classmethod
    def load(cls, directory: Path | str, calibration: Path | str | None = None) -> Controller:
        """An export directory; the calibration defaults to its servos.json."""
        directory = Path(directory)
        spec, arrays = read_export(directory)
        try:
            policy = MlpPolicy.from_spec(spec["policy"], spec.get("normalizer"), arrays)
        except (KeyError, TypeError, AttributeError) as exc:
            raise ExportError(f"{directory / SPEC_FILE}: malformed policy entry: {type(exc).__name__} {exc}") from None
        return cls(spec, policy, Calibration.load(Path(calibration) if calibration else directory / CALIBRATION_FILE))

    # --- the control loop ---------------------------------------------------------------------
    def reset(self, command: Command | tuple[float, float, float] | None = None) -> np.ndarray:
        """Gait clock to its start; returns the joint targets of the first pose (the stand the
        simulated robot starts every episode in): send them, and let the robot settle, first. A
        steering export starts with `command` (default: stand still), as SpotMicroEnv.reset."""
        self.gait.reset()
        self.last_action = np.zeros(ACTION_DIM)
        if self.takes_command:
            self.set_command(Command() if command is None else command)
        elif command is not None:
            raise ValueError("this export was trained without commands: its policy takes none")
        return self._env_path(None)

    def observation(self, **readings: np.ndarray) -> np.ndarray:
        """The policy's observation from sensor readings, by segment name (imu, contacts, ...: see
        controller.json), with the values the controller makes itself (leg phases) filled in and
        every value saturated at its sensor's full scale, as in the simulator."""
        own = self._gait_values()
        wanted = {name for name, _, source in self._segments if source not in OWN_SOURCES}
        if set(readings) != wanted:
            raise ValueError(f"observation needs the readings {sorted(wanted)}, got {sorted(readings)}")
        parts = []
        for name, size, source in self._segments:
            value = own[name]() if source in OWN_SOURCES else np.asarray(readings[name], dtype=float).reshape(-1)
            if value.shape != (size,):
                raise ValueError(f"reading {name!r} must have {size} values, got {value.size}")
            parts.append(value)
        obs = np.concatenate(parts).astype(np.float32)
        return np.clip(obs, self._low, self._high, out=obs)

    def readings(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The inverse of `observation` for the sensor segments: what a robot's sensors would
        have read, cut out of a full observation (a recorded or simulated one)."""
        out, start = {}, 0
        for name, size, source in self._segments:
            if source not in OWN_SOURCES:
                out[name] = np.asarray(obs[start : start + size])
            start += size
        return out

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(14,) the trained policy's deterministic action for one observation."""
        x = np.asarray(obs)
        if x.shape != (self.observation_dim,):
            raise ValueError(f"observation must have {self.observation_dim} values, got shape {x.shape}")
        if not np.isfinite(x).all():
            bad = int(np.flatnonzero(~np.isfinite(x))[0])
            raise ValueError(f"observation[{bad}] is {x[bad]}: readings must be finite")
        return self.policy(x)

    def step(self, obs: np.ndarray) -> np.ndarray:
        """(12,) joint targets (rad) for this control period: act, then advance the gait (steered
        to the command the observation holds, for a steering export)."""
        self.last_action = self.act(obs)
        if self._command_slice is not None:
            self.set_command(np.asarray(obs)[self._command_slice])
        return self._env_path(self.last_action)

    def pulse_widths(self, q: np.ndarray) -> np.ndarray:
        """(12,) servo pulse widths (µs) for joint targets, inside the calibrated limits."""
        return self.calibration.pulse_widths(q)

    # --- what must stay identical to the simulator ---------------------------------------------
    def _env_path(self, action: np.ndarray | None) -> np.ndarray:
        """THE one mirror of the simulator's action -> joint-target path: SpotMicroEnv.step in
        spotbench/envs/spot_env.py (clip the action, the action filter, gait.advance, legs_ik(gait.foot_targets(a)),
        the servo bank bounding targets to the joint limits), and SpotMicroEnv.reset for
        action None (the gait's first pose under the zero action). Change the two together; the
        deploy tests replay env episodes through here and fail on any difference."""
        if action is None:
            a = np.zeros(ACTION_DIM)
            self.action_filter.reset()
        else:
            a = self.action_filter(np.clip(action, -1.0, 1.0))
            self.gait.advance(self.control_dt, a)
        self._applied = a
        return np.clip(legs_ik(self.gait.foot_targets(a)), self._lower, self._upper)

    def _gait_values(self) -> dict[str, Callable[[], np.ndarray]]:
        """Observation values the controller makes itself, by segment name."""
        return {
            "leg_phases": lambda: self.gait.leg_phases,
            "last_action": lambda: self._applied.copy(),
            "command": lambda: np.array(self.command, dtype=float),
        }


def _command_segment(layout: dict[str, Any]) -> tuple[slice | None, tuple[tuple[float, float], ...] | None]:
    """Where the command sits in the observation and its trained ranges; (None, None) without one."""
    start = 0
    for segment in layout["segments"]:
        size = len(segment["values"])
        if segment["source"] == "command":
            ranges = tuple((float(lo), float(hi)) for lo, hi in segment["ranges"])
            return slice(start, start + size), ranges
        start += size
    return None, None
