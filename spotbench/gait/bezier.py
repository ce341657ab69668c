"""Bezier gait-phase generator (paper section 3.3, eq. 1): a trot whose timing, foot clearance and
per-leg foot placement the policy modulates.

Each leg has a cyclic phase phi in [0, 1), offset by the trot pattern (FL 0, FR 0.5, BL 0.5,
BR 0). For phi below the swing fraction the foot swings from lift-off (rear of the stride) to
touch-down (front) along two cubic Beziers of eq. 1 that meet at the apex; otherwise it sweeps back
along the ground at constant speed, which pushes the body forward. Positions are offsets from the
leg's neutral foot position in its hip frame.

The path is C1 in phase: the swing leaves the ground with the stance's backward speed and zero
vertical speed, and touches down the same way. One cubic cannot do that (zero vertical speed at
both ends leaves its height at zero), hence two per swing, still eq. 1 each (a deviation from one
cubic for the whole swing, stated). The single cubic of the first version lifted off and touched
down with zero horizontal speed against the stance's 0.32 m/s, and jumped 0.64 m/s vertically at
lift-off: a joint-acceleration source built into the gait.

The 14 action values, each in [-1, 1] and two-sided (prior art could only lower the clearance):
  [0]      step timing: phase rate x (1 + timing_range * a), i.e. the gait period shortens or
           lengthens by up to 25 %
  [1]      foot clearance: swing height x (1 + clearance_range * a), 2 to 6 cm by default
  [2:14]   a 3-D residual per leg (FL, FR, BL, BR; x y z each, body axes), scaled by
           residual_range. Eq. 1 adds Delta p_{i,k} to the leg's control points; with one 3-D value
           per leg, shared by its four control points, the Bernstein weights summing to one make
           that a shift of the whole swing curve. The same shift is applied to the stance sweep, so
           the foot path stays continuous: the residual is a foot-placement offset.
With a zero action the generator is the nominal open-loop trot.

Steering (issue 41, `set_command`): with a body-velocity command (spotbench.gait.command) the
stance no longer sweeps a fixed stride along x but integrates: each stance foot moves at minus
the body's velocity at that foot, -(v + w x r), and each swing lands it ahead by half the coming
stance's travel, so that the stance is centred on the neutral foot (the geometry, and the limits
of what may be asked, are spotbench.gait.steer's). The command the gait follows is slew-rate
limited (command_accel, command_yaw_accel) and the foot positions are state, so neither a start,
a stop nor a change of command makes a foot target jump. The action keeps its meaning on top:
timing scales the phase rate, hence cadence and speed together (as it does for the fixed
stride), clearance the swing height, the residuals shift each foot. Without a command (None, the
paper's task) the gait is the fixed stride, computed by the same code as before steering
existed, bit for bit, its start-up ramp included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from spotbench.gait.command import Command
from spotbench.gait.curves import cubic_bezier
from spotbench.gait.steer import (
    NEUTRAL_FEET_XY,
    CommandLimits,
    command_limits,
    foot_velocity,
    ground_point_after,
    swing_horizontal,
    swing_vertical,
    touchdown_point,
)
from spotbench.robot import spec

__all__ = ["ACTION_DIM", "NUM_LEGS", "TROT_OFFSETS", "BezierGait", "Command", "GaitConfig", "cubic_bezier"]

NUM_LEGS = len(spec.LEG_NAMES)
ACTION_DIM = 2 + 3 * NUM_LEGS
"""The paper's 14 action values: timing, clearance and a 3-D residual per leg."""
TROT_OFFSETS = np.array([0.0, 0.5, 0.5, 0.0])
"""Phase offsets of FL, FR, BL, BR: diagonal pairs move together."""


@dataclass(frozen=True)
class GaitConfig:
    """Nominal trot of the real SpotMicro. 0.5 s period (2 Hz steps, which DS3218 servos follow:
    the swing's peak joint speed, 6.8 rad/s, stays under their no-load speed on an empty battery,
    7.58 rad/s; spotbench.gait.steer), 8 cm stride (0.32 m/s if nothing slipped), 4 cm clearance
    over a 30 cm-long robot."""

    period: float = 0.5
    stride: float = 0.08
    clearance: float = 0.04
    swing_fraction: float = 0.5
    timing_range: float = 0.25
    clearance_range: float = 0.5
    residual_range: tuple[float, float, float] = (0.03, 0.02, 0.03)
    action_filter_hz: float = 4.0
    """Cut-off of the low-pass filter between policy and gait (spotbench.gait.action_filter); 0
    passes actions through, as the paper's environment does. Not in the paper; the same for all
    three algorithms. With it PPO learns (scripts/ablation.py: +41.8 over the open-loop gait,
    2 SE 15.9, at 150 k steps) where without it every setting tried fell 90 to 650 below."""
    startup: float = 1.0
    """Seconds over which the stride grows from 0 to full after a reset. Starting at full stride
    from a standstill kicks the robot into a 20 degree turn in its first step; real robots ramp."""
    command_accel: float = 0.4
    """Slew-rate limit (m/s^2) of the forward and lateral speed the steered gait follows: a new
    command is approached at this rate. The fixed stride's start-up ramp (0 to 0.32 m/s in 1 s,
    0.32 m/s^2) was set because a full stride from rest kicks a 20 degree turn; this is that
    foot acceleration rounded up, for every change of command (0 to 0.3 m/s in 0.75 s)."""
    command_yaw_accel: float = 2.5
    """Slew-rate limit (rad/s^2) of the yaw rate the steered gait follows: the same 0.4 m/s^2 at
    the feet, 0.149 m from the body centre (0 to 1 rad/s in 0.4 s)."""
    lift_travel: float = 0.01
    """Steered gait only: a swing whose foot travels less than this (m) lifts only that fraction
    of the clearance, so a zero command stands on four feet instead of stepping in place (0 lifts
    always, stepping in place). Standing holds position and heading better, measured by
    benchmarks/command_envelope.py (docs/steering.md)."""

    def __post_init__(self) -> None:
        if not (self.period > 0 and self.stride >= 0 and self.clearance >= 0 and 0 < self.swing_fraction < 1):
            raise ValueError(f"gait needs period > 0, stride >= 0, clearance >= 0, 0 < swing_fraction < 1, got {self}")
        if self.action_filter_hz < 0:
            raise ValueError(f"action_filter_hz must be >= 0, got {self.action_filter_hz}")
        if not (0 <= self.timing_range < 1 and 0 <= self.clearance_range <= 1):
            raise ValueError("timing_range must be in [0, 1) and clearance_range in [0, 1]")
        if not (self.command_accel > 0 and self.command_yaw_accel > 0 and self.lift_travel >= 0):
            raise ValueError(
                f"command_accel and command_yaw_accel must be > 0 and lift_travel >= 0, got "
                f"{self.command_accel}, {self.command_yaw_accel}, {self.lift_travel}"
            )

    @property
    def stance_time(self) -> float:
        """Seconds a foot stays on the ground per cycle at zero timing action."""
        return (1.0 - self.swing_fraction) * self.period

    @property
    def nominal_speed(self) -> float:
        """The fixed stride's forward speed if nothing slipped (m/s): stride over stance time."""
        return self.stride / self.stance_time


class BezierGait:
    """Phase clock and foot-trajectory generator for the four legs: the paper's fixed stride, or
    with `set_command` the steered gait (module docstring)."""

    def __init__(self, config: GaitConfig = GaitConfig()) -> None:
        self.config = config
        self.phase = 0.0
        self.elapsed = 0.0
        self._neutral_list = [spec.stand_foot_position(leg).tolist() for leg in range(NUM_LEGS)]
        self._target: Command | None = None
        """The command asked for (inside the limits), or None: the fixed stride."""
        self._steering = False
        """Whether the steered code path runs: from set_command on, until a reset without command."""
        self._current = Command()
        """The command the feet follow now: the target, approached at the slew-rate limits."""
        self._offsets = [[0.0, 0.0] for _ in range(NUM_LEGS)]
        """Steered path: each stance foot's horizontal offset from its neutral foot (body axes), and
        each swinging foot's lift-off point."""

    def reset(self) -> None:
        """Phase clock to its start, every foot on its neutral point. A command set before stays
        the target (approached from rest); without one the gait is the fixed stride again."""
        self.phase = 0.0
        self.elapsed = 0.0
        self._steering = self._target is not None
        self._current = Command()
        self._offsets = [[0.0, 0.0] for _ in range(NUM_LEGS)]

    # --- steering -----------------------------------------------------------------------------
    @property
    def limits(self) -> CommandLimits:
        """What this gait can be asked (spotbench.gait.steer.command_limits)."""
        cfg = self.config
        return command_limits(cfg.period, cfg.swing_fraction, cfg.clearance, tuple(cfg.residual_range))

    @property
    def command(self) -> Command | None:
        """The command the gait is steering to (scaled into its limits), or None."""
        return self._target

    @property
    def current_command(self) -> Command:
        """The command the feet follow at this instant (the target behind the slew-rate limit);
        with the fixed stride, the forward speed it sweeps its feet at."""
        if self._steering:
            return self._current
        return Command(self.config.nominal_speed * self.stride_scale, 0.0, 0.0)

    def set_command(self, command: Command | tuple[float, float, float] | None) -> None:
        """Steer to `command` (vx m/s, vy m/s, wz rad/s, body axes; scaled down uniformly into the
        limits), from now on; the feet reach it at the slew-rate limits, without a jump. None: no
        command. Before any command that is the fixed stride, untouched; once steering, None
        steers to the fixed stride's speed until the next reset, which returns to the fixed
        stride itself (switching code paths mid-stride would make the feet jump)."""
        if command is None:
            self._target = None
            return
        target = self.limits.saturate(Command.of(command))
        if not self._steering:
            self._start_steering()
        self._target = target

    def _start_steering(self) -> None:
        """Take the fixed stride's foot positions and speed over as the steered gait's state, so
        that a command given mid-walk continues the feet where they are."""
        cfg = self.config
        stride = cfg.stride * self.stride_scale
        half, sf = 0.5 * stride, cfg.swing_fraction
        for leg, phase in enumerate(self.leg_phases.tolist()):
            dx = -half if phase < sf else half - stride * (phase - sf) / (1.0 - sf)
            self._offsets[leg] = [dx, 0.0]
        self._current = self.current_command
        self._steering = True

    def _slew(self, dt: float) -> None:
        cfg = self.config
        target = self._target or Command(cfg.nominal_speed, 0.0, 0.0)
        step = (cfg.command_accel * dt, cfg.command_accel * dt, cfg.command_yaw_accel * dt)
        self._current = Command(
            *(now + min(max(goal - now, -limit), limit) for now, goal, limit in zip(self._current, target, step))
        )

    def _touchdown(self, leg: int) -> tuple[float, float]:
        return touchdown_point(leg, self._current, 0.5 * self.config.stance_time)

    def _advance_steered(self, dphase: float) -> None:
        """Move each foot through the phase interval dphase: stance feet by the inverse of the
        body's motion under the current command over the stance time it spans (period x phase: the
        timing action scales the speed, as for the fixed stride), swings that end land on their
        touch-down points; a foot lifting off keeps its last stance point as its lift-off point."""
        cfg = self.config
        sf, period, command = cfg.swing_fraction, cfg.period, self._current
        old = self.leg_phases.tolist()
        new = ((self.phase + dphase) % 1.0 + TROT_OFFSETS) % 1.0
        for leg in range(NUM_LEGS):
            phase, left = old[leg], dphase
            swinging = phase < sf
            offset = self._offsets[leg]
            while left > 0.0:
                if swinging:
                    span = sf - phase
                    if left < span:
                        break
                    offset = list(self._touchdown(leg))
                    phase, left, swinging = sf, left - span, False
                else:
                    span = min(left, 1.0 - phase)
                    nx, ny = NEUTRAL_FEET_XY[leg]
                    x, y = ground_point_after(nx + offset[0], ny + offset[1], command, span * period)
                    offset = [x - nx, y - ny]
                    phase, left = phase + span, left - span
                    if phase >= 1.0:
                        phase, swinging = 0.0, True
            # The clock's own phase decides what the foot is doing (the loop's sums may round the
            # other way at a boundary): a foot the clock puts on the ground stands where it landed.
            if swinging and new[leg] >= sf:
                offset = list(self._touchdown(leg))
            self._offsets[leg] = offset

    def _steered_feet(self, a: list[float]) -> list[list[float]]:
        """Horizontal and vertical foot offsets (dx, dy, dz) of the steered gait at this phase."""
        cfg = self.config
        sf, period, command = cfg.swing_fraction, cfg.period, self._current
        clearance = cfg.clearance * (1.0 + cfg.clearance_range * a[1])
        feet = []
        for leg, phase in enumerate(self.leg_phases.tolist()):
            dx, dy = self._offsets[leg]
            if phase >= sf:
                feet.append([dx, dy, 0.0])
                continue
            s = 2.0 * phase / sf
            tx, ty = self._touchdown(leg)
            lift_x, lift_y = foot_velocity(leg, dx, dy, command)
            land_x, land_y = foot_velocity(leg, tx, ty, command)
            height = clearance
            if cfg.lift_travel > 0.0:
                height *= min(1.0, math.hypot(tx - dx, ty - dy) / cfg.lift_travel)
            feet.append(
                [
                    swing_horizontal(dx, tx, lift_x * period, land_x * period, s, sf),
                    swing_horizontal(dy, ty, lift_y * period, land_y * period, s, sf),
                    swing_vertical(height, s),
                ]
            )
        return feet

    # --- the gait -----------------------------------------------------------------------------
    @property
    def stride_scale(self) -> float:
        """Fraction of the nominal stride in use (the start-up ramp)."""
        startup = self.config.startup
        return 1.0 if startup <= 0.0 else min(1.0, self.elapsed / startup)

    @property
    def leg_phases(self) -> np.ndarray:
        """Phase of each leg in [0, 1)."""
        return (self.phase + TROT_OFFSETS) % 1.0

    def swing_segments(self, stride: float, clearance: float) -> tuple[tuple[tuple[float, float], ...], ...]:
        """Control points (x, z) of the swing's two cubic Beziers, lift-off to apex and apex to
        touch-down, relative to the neutral foot. Each segment spans half the swing, so a unit of
        its parameter is swing_fraction/2 of phase; the end points' neighbours give the stance's
        speed (stride/(1 - swing_fraction) per unit phase, backwards) and zero vertical speed;
        at the apex, height `clearance` and a forward speed of the stride per unit parameter."""
        sf = self.config.swing_fraction
        half = 0.5 * stride
        edge = stride * sf / (2.0 * (1.0 - sf)) / 3.0
        """Third of the stance's backward travel per unit segment parameter."""
        apex = 2.0 * half / 3.0
        lift = ((-half, 0.0), (-half - edge, 0.0), (-apex, clearance), (0.0, clearance))
        land = ((0.0, clearance), (apex, clearance), (half + edge, 0.0), (half, 0.0))
        return lift, land

    def foot_targets(self, action: np.ndarray) -> np.ndarray:
        """Foot targets (4, 3) in the hip frames at the current phase for `action`. Scalar math
        per leg: it runs every control step, where floats beat numpy on 4x3 arrays."""
        cfg = self.config
        a = action.tolist() if isinstance(action, np.ndarray) else list(action)
        rx, ry, rz = cfg.residual_range
        if self._steering:
            feet = []
            for leg, ((dx, dy, dz), neutral) in enumerate(zip(self._steered_feet(a), self._neutral_list)):
                base = 2 + 3 * leg
                feet.append(
                    [
                        neutral[0] + dx + rx * a[base],
                        neutral[1] + dy + ry * a[base + 1],
                        neutral[2] + dz + rz * a[base + 2],
                    ]
                )
            return np.array(feet)
        clearance = cfg.clearance * (1.0 + cfg.clearance_range * a[1])
        stride = cfg.stride * self.stride_scale
        segments = self.swing_segments(stride, clearance)
        half, swing_fraction = 0.5 * stride, cfg.swing_fraction
        feet = []
        for leg, (phase, neutral) in enumerate(zip(self.leg_phases.tolist(), self._neutral_list)):
            if phase < swing_fraction:
                s = 2.0 * phase / swing_fraction
                (x0, z0), (x1, z1), (x2, z2), (x3, z3) = segments[0 if s < 1.0 else 1]
                u = s if s < 1.0 else s - 1.0
                dx, dz = cubic_bezier(x0, x1, x2, x3, u), cubic_bezier(z0, z1, z2, z3, u)
            else:
                dx, dz = half - stride * (phase - swing_fraction) / (1.0 - swing_fraction), 0.0
            base = 2 + 3 * leg
            feet.append(
                [neutral[0] + dx + rx * a[base], neutral[1] + ry * a[base + 1], neutral[2] + dz + rz * a[base + 2]]
            )
        return np.array(feet)

    def advance(self, dt: float, action: np.ndarray) -> None:
        """Move the phase clock on by dt at the rate that the timing action sets; when steering,
        the command on towards its target and the feet with it."""
        rate = (1.0 + self.config.timing_range * float(action[0])) / self.config.period
        if self._steering:
            self._slew(dt)
            self._advance_steered(rate * dt)
        self.phase = (self.phase + rate * dt) % 1.0
        self.elapsed += dt
