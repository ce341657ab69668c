"""The geometry of the steered gait (issue 41): where a stance foot goes when the body moves with a
body-velocity command, where the swing puts it down, and how fast the legs can do it (the
command limits). Pure Python and numpy; spotbench.gait.bezier.BezierGait uses it.

Stance. A foot on the ground stays where it is in the world; in the body frame it therefore moves
at minus the body's velocity at the foot, -(v + w x r), r the foot's position from the body
centre. For a command held over a time tau the body's motion is a planar rigid motion (a turn
of w tau about the instantaneous centre of rotation, or a translation when w = 0), and
`ground_point_after` applies its inverse exactly, so a stance foot on a curved path stays on the
circle about that centre instead of drifting outwards as an Euler step would.

Touch-down (Raibert-style, with no velocity feedback: the open-loop gait knows only the command).
A swing ends where the stance that follows is centred on the neutral foot: the point that the
stance motion carries onto the neutral foot after half the stance time. So with a steady command
the stance sweeps symmetrically about the stand pose, and a zero command puts every foot back
on it. Unlike spot_mini_mini, whose yaw scales with its step length (zero step length, zero
turn), the yaw here moves every foot along its own arc about the body centre, so the robot turns
in place.

Swing. Two cubic Beziers per swing (eq. 1 each, as the paper's fixed stride in bezier.py), from
the lift-off point to the touch-down point, meeting at the apex halfway; horizontal control
points chosen so that the foot leaves and lands with the stance's velocity (C1 at both ends), the
apex at the mid-point with the chord's velocity. For the fixed stride (lift-off -stride/2,
touch-down +stride/2 along x) these are the control points of BezierGait.swing_segments.

Limits. A command is kept inside a box of per-foot speeds (the body's velocity at each foot,
v + w x r, which is also its stance speed): forward, backward and sideways. Each bound is the
lower of two:
- the servos' speed: the swing carries the foot over the whole stance travel (speed x stance
  time) in the swing time; its peak joint speed (nominal clearance, zero action) must stay
  within the DS3218's no-load speed at the battery's empty end (7.0 V: 7.58 rad/s, robot/spec.py)
  -- the fastest a loaded servo could follow is below that;
- the legs' reach: the stance's extreme point plus the policy's residual range must stay inside
  the IK workspace and the joint limits at the stand height (robot/kinematics.py, spec.py).
`command_limits` computes both for every leg and direction (docs/steering.md lists the numbers);
the servo speed binds. The limits of pure commands (forward, backward, lateral, yaw in place)
follow from the box and the neutral feet's positions.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from spotbench.gait.command import Command
from spotbench.gait.curves import cubic_bezier
from spotbench.robot import spec
from spotbench.robot.kinematics import leg_fk, leg_ik

NUM_LEGS = len(spec.LEG_NAMES)
NEUTRAL_FEET_XY: tuple[tuple[float, float], ...] = tuple(
    (float(spec.hip_position(leg)[0] + spec.stand_foot_position(leg)[0]),
     float(spec.hip_position(leg)[1] + spec.stand_foot_position(leg)[1]))
    for leg in range(NUM_LEGS)
)  # fmt: skip
"""Neutral feet in the body frame's ground plane (x, y from the body centre): (+-0.115, +-0.094) m."""
LOW_BATTERY_SERVO_SPEED = spec.SERVO.no_load_speed_at(spec.BATTERY_VOLTAGE_RANGE[0])
"""The DS3218's no-load speed on an empty 2S battery (7.0 V): 7.58 rad/s, the servo-speed bound."""


def rigid_displacement(command: Command, tau: float) -> tuple[float, float, float]:
    """The body's displacement (dx, dy in its initial axes, turn angle) after moving with
    `command` for tau seconds: exact for a constant planar twist (well-conditioned as w -> 0)."""
    vx, vy, wz = command
    theta = wz * tau
    if theta == 0.0:
        along, across = tau, 0.0
    else:
        along = tau * math.sin(theta) / theta
        across = tau * 2.0 * math.sin(0.5 * theta) ** 2 / theta
    return vx * along - vy * across, vx * across + vy * along, theta


def ground_point_after(x: float, y: float, command: Command, tau: float) -> tuple[float, float]:
    """Where a point fixed on the ground, now at (x, y) in the body frame, is in the body frame
    after the body has moved with `command` for tau seconds (tau < 0: where it was)."""
    dx, dy, theta = rigid_displacement(command, tau)
    c, s = math.cos(theta), math.sin(theta)
    px, py = x - dx, y - dy
    return c * px + s * py, -s * px + c * py


def touchdown_point(leg: int, command: Command, half_stance: float) -> tuple[float, float]:
    """Touch-down offset from the neutral foot (body axes) that centres the coming stance on the
    neutral foot: the ground point that the stance motion carries onto it in half_stance seconds."""
    nx, ny = NEUTRAL_FEET_XY[leg]
    x, y = ground_point_after(nx, ny, command, -half_stance)
    return x - nx, y - ny


def foot_velocity(leg: int, dx: float, dy: float, command: Command) -> tuple[float, float]:
    """Velocity (m/s, body axes) of a ground point at offset (dx, dy) from the leg's neutral foot,
    seen from the body: -(v + w x r)."""
    nx, ny = NEUTRAL_FEET_XY[leg]
    vx, vy, wz = command
    return -(vx - wz * (ny + dy)), -(vy + wz * (nx + dx))


def swing_horizontal(
    start: float, end: float, start_rate: float, end_rate: float, s: float, swing_fraction: float
) -> float:
    """One horizontal coordinate of the swing at swing parameter s in [0, 2] (0 lift-off, 1 apex,
    2 touch-down): two cubic Beziers; start_rate and end_rate are the stance's rates (per unit
    gait phase) at lift-off and touch-down, which the swing meets (C1)."""
    seg = swing_fraction / 6.0  # a third of the phase one segment spans
    mid, chord = 0.5 * (start + end), (end - start) / 3.0
    if s < 1.0:
        return cubic_bezier(start, start + seg * start_rate, mid - chord, mid, s)
    return cubic_bezier(mid, mid + chord, end - seg * end_rate, end, s - 1.0)


def swing_vertical(clearance: float, s: float) -> float:
    """Swing height at swing parameter s in [0, 2]: zero vertical speed at lift-off, apex and
    touch-down (the control points of BezierGait.swing_segments)."""
    if s < 1.0:
        return cubic_bezier(0.0, 0.0, clearance, clearance, s)
    return cubic_bezier(clearance, clearance, 0.0, 0.0, s - 1.0)


@dataclass(frozen=True)
class CommandLimits:
    """What the gait can be asked (module docstring): the box of per-foot speeds, and the pure
    commands' limits that follow from it."""

    foot_forward: float
    """Largest forward speed of the body at any foot (m/s)."""
    foot_backward: float
    """Largest backward speed of the body at any foot (m/s)."""
    foot_lateral: float
    """Largest sideways speed of the body at any foot, either side (m/s)."""
    reach: dict[str, float]
    """The reach bound of each box side (m/s): stance half-travel to the workspace's edge, less
    the residual range, over half the stance time. For the record: the servos bind."""
    servo: dict[str, float]
    """The servo-speed bound of each box side (m/s)."""

    @property
    def vx_forward(self) -> float:
        """Largest forward command (m/s)."""
        return self.foot_forward

    @property
    def vx_backward(self) -> float:
        """Largest backward command (m/s, a magnitude)."""
        return self.foot_backward

    @property
    def vy(self) -> float:
        """Largest lateral command (m/s), either side."""
        return self.foot_lateral

    @property
    def wz(self) -> float:
        """Largest yaw rate in place (rad/s), either way: each foot's w x r inside the box."""
        return min(
            min(self.foot_backward, self.foot_forward) / max(abs(y) for _, y in NEUTRAL_FEET_XY),
            self.foot_lateral / max(abs(x) for x, _ in NEUTRAL_FEET_XY),
        )

    def scale(self, command: Command) -> float:
        """The factor in (0, 1] that brings `command` inside the box (1: it is inside)."""
        vx, vy, wz = command
        factor = 1.0
        for nx, ny in NEUTRAL_FEET_XY:
            ux, uy = vx - wz * ny, vy + wz * nx
            bound_x = self.foot_forward if ux > 0 else self.foot_backward
            if abs(ux) > bound_x:
                factor = min(factor, bound_x / abs(ux))
            if abs(uy) > self.foot_lateral:
                factor = min(factor, self.foot_lateral / abs(uy))
        return factor

    def saturate(self, command: Command) -> Command:
        """`command` scaled down uniformly (its direction and curvature kept) to fit the box."""
        factor = self.scale(command)
        return command if factor == 1.0 else Command(command.vx * factor, command.vy * factor, command.wz * factor)


def swing_peak_joint_speed(
    leg: int, ux: float, uy: float, period: float, swing_fraction: float, clearance: float, samples: int = 120
) -> float:
    """The largest joint speed (rad/s) over one swing of `leg` for a steady body velocity (ux, uy)
    at the foot (m/s): the swing carries the foot from -u T/2 to +u T/2 (T the stance time) in
    the swing time, leaving and landing at the stance speed, at zero action."""
    stance = (1.0 - swing_fraction) * period
    neutral = spec.stand_foot_position(leg)
    side = spec.leg_side(leg)
    rate_x, rate_y = -ux * period, -uy * period  # stance rate per unit phase
    half_x, half_y = 0.5 * ux * stance, 0.5 * uy * stance
    previous = None
    dt = swing_fraction * period / samples
    peak = 0.0
    for i in range(samples + 1):
        s = 2.0 * i / samples
        foot = (
            neutral[0] + swing_horizontal(-half_x, half_x, rate_x, rate_x, s, swing_fraction),
            neutral[1] + swing_horizontal(-half_y, half_y, rate_y, rate_y, s, swing_fraction),
            neutral[2] + swing_vertical(clearance, s),
        )
        q = leg_ik(foot, side)
        if previous is not None:
            peak = max(peak, max(abs(a - b) for a, b in zip(q, previous)) / dt)
        previous = q
    return peak


def _within_joint_limits(leg: int, dx: float, dy: float) -> bool:
    """The foot at offset (dx, dy) from neutral, at the stand height, is reached inside the joint
    limits (IK projects unreachable targets onto the workspace: compare the FK to the target)."""
    neutral = spec.stand_foot_position(leg)
    target = [float(neutral[0]) + dx, float(neutral[1]) + dy, float(neutral[2])]
    q: np.ndarray = np.array(leg_ik(target, spec.leg_side(leg)))
    reached = np.allclose(leg_fk(q[None], np.array([spec.leg_side(leg)]))[0], target, atol=1e-6)
    return bool(reached and np.all(q >= spec.JOINT_LOWER) and np.all(q <= spec.JOINT_UPPER))


def _bisect(ok: Callable[[float], bool], high: float, iterations: int = 30) -> float:
    """The largest x in [0, high] with ok(x), for ok true at 0 and monotone."""
    low = 0.0
    if ok(high):
        return high
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if ok(mid) else (low, mid)
    return low


DIRECTIONS: dict[str, tuple[float, float]] = {
    "forward": (1.0, 0.0),
    "backward": (-1.0, 0.0),
    "left": (0.0, 1.0),
    "right": (0.0, -1.0),
}


@functools.cache
def command_limits(
    period: float, swing_fraction: float, clearance: float, residual_range: tuple[float, float, float]
) -> CommandLimits:
    """The gait's command limits for its period, swing fraction, nominal clearance and residual
    range (GaitConfig): module docstring. Computed once per gait (tens of milliseconds)."""
    stance = (1.0 - swing_fraction) * period
    servo: dict[str, float] = {}
    reach: dict[str, float] = {}
    for name, (ex, ey) in DIRECTIONS.items():
        residual = residual_range[0] if ex else residual_range[1]
        by_servo, by_reach = [], []
        for leg in range(NUM_LEGS):

            def fast_enough(u: float, leg: int = leg, ex: float = ex, ey: float = ey) -> bool:
                peak = swing_peak_joint_speed(leg, u * ex, u * ey, period, swing_fraction, clearance)
                return peak <= LOW_BATTERY_SERVO_SPEED

            def reachable(h: float, leg: int = leg, ex: float = ex, ey: float = ey) -> bool:
                return _within_joint_limits(leg, h * ex, h * ey)

            by_servo.append(_bisect(fast_enough, 2.0))
            by_reach.append(max(_bisect(reachable, 0.3) - residual, 0.0) / (0.5 * stance))
        servo[name], reach[name] = min(by_servo), min(by_reach)
    bound = {name: min(servo[name], reach[name]) for name in DIRECTIONS}
    return CommandLimits(
        foot_forward=bound["forward"],
        foot_backward=bound["backward"],
        foot_lateral=min(bound["left"], bound["right"]),
        reach=reach,
        servo=servo,
    )
