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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spotbench.robot import spec

NUM_LEGS = len(spec.LEG_NAMES)
ACTION_DIM = 2 + 3 * NUM_LEGS
"""The paper's 14 action values: timing, clearance and a 3-D residual per leg."""
TROT_OFFSETS = np.array([0.0, 0.5, 0.5, 0.0])
"""Phase offsets of FL, FR, BL, BR: diagonal pairs move together."""


@dataclass(frozen=True)
class GaitConfig:
    """Nominal trot of the real SpotMicro. 0.5 s period (2 Hz steps, which DS3218 servos follow
    with margin: the swing's peak joint speed stays under half the no-load speed), 8 cm stride
    (0.32 m/s if nothing slipped), 4 cm clearance over a 30 cm-long robot."""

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

    def __post_init__(self) -> None:
        if not (self.period > 0 and self.stride >= 0 and self.clearance >= 0 and 0 < self.swing_fraction < 1):
            raise ValueError(f"gait needs period > 0, stride >= 0, clearance >= 0, 0 < swing_fraction < 1, got {self}")
        if self.action_filter_hz < 0:
            raise ValueError(f"action_filter_hz must be >= 0, got {self.action_filter_hz}")
        if not (0 <= self.timing_range < 1 and 0 <= self.clearance_range <= 1):
            raise ValueError("timing_range must be in [0, 1) and clearance_range in [0, 1]")


def cubic_bezier(p0: float, p1: float, p2: float, p3: float, s: float) -> float:
    """Eq. 1 for one coordinate: sum_k C(3,k) (1-s)^(3-k) s^k P_k."""
    t = 1.0 - s
    return t * t * t * p0 + 3.0 * t * t * s * p1 + 3.0 * t * s * s * p2 + s * s * s * p3


class BezierGait:
    """Phase clock and foot-trajectory generator for the four legs."""

    def __init__(self, config: GaitConfig = GaitConfig()) -> None:
        self.config = config
        self.phase = 0.0
        self.elapsed = 0.0
        self._neutral_list = [spec.stand_foot_position(leg).tolist() for leg in range(NUM_LEGS)]

    def reset(self) -> None:
        self.phase = 0.0
        self.elapsed = 0.0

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
        clearance = cfg.clearance * (1.0 + cfg.clearance_range * a[1])
        stride = cfg.stride * self.stride_scale
        segments = self.swing_segments(stride, clearance)
        half, swing_fraction = 0.5 * stride, cfg.swing_fraction
        rx, ry, rz = cfg.residual_range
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
        """Move the phase clock on by dt at the rate that the timing action sets."""
        rate = (1.0 + self.config.timing_range * float(action[0])) / self.config.period
        self.phase = (self.phase + rate * dt) % 1.0
        self.elapsed += dt
