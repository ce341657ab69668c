"""Leg kinematics of the SpotMicro, vectorised over legs.

Joint convention (see spec): q0 abduction about the hip-frame x axis, q1 hip pitch and q2 knee
about the leg-plane y axis. A foot position is the foot sphere's centre in the hip frame.

    foot = Rx(q0) @ ( sagittal(q1, q2) + [0, side*SHOULDER_OFFSET, 0] )
    sagittal(q1, q2) = -L1*[sin q1, 0, cos q1] - L2*[sin(q1+q2), 0, cos(q1+q2)]

Inverse kinematics picks the knee-backwards branch (q2 <= 0) and the foot below the hip. Targets
outside the workspace are projected onto its boundary, so IK never returns NaN: a policy's
residuals can push a target anywhere and the robot still gets a valid command.
"""

from __future__ import annotations

import numpy as np

from spotbench.robot import spec

_SIDES = np.array([spec.leg_side(leg) for leg in range(len(spec.LEG_NAMES))])
_HIPS = np.stack([spec.hip_position(leg) for leg in range(len(spec.LEG_NAMES))])
_L1, _L2, _D = spec.UPPER_LEG, spec.LOWER_LEG, spec.SHOULDER_OFFSET
# Stay this far inside the singular boundaries (fully stretched or folded leg).
_REACH_MARGIN = 1e-6
REACH_MAX = _L1 + _L2 - _REACH_MARGIN
REACH_MIN = abs(_L1 - _L2) + _REACH_MARGIN


def leg_fk(angles: np.ndarray, sides: np.ndarray = _SIDES) -> np.ndarray:
    """Foot positions (..., 3) in the hip frames from joint angles (..., 3)."""
    q0, q1, q2 = angles[..., 0], angles[..., 1], angles[..., 2]
    xs = -_L1 * np.sin(q1) - _L2 * np.sin(q1 + q2)
    zs = -_L1 * np.cos(q1) - _L2 * np.cos(q1 + q2)
    ys = sides * _D
    c0, s0 = np.cos(q0), np.sin(q0)
    return np.stack([xs, c0 * ys - s0 * zs, s0 * ys + c0 * zs], axis=-1)


def leg_ik(feet: np.ndarray, sides: np.ndarray = _SIDES) -> np.ndarray:
    """Joint angles (..., 3) that put the feet (..., 3, hip frames) where asked, or as near as
    the leg reaches: a target closer to the abduction axis than the shoulder offset, or out of
    the upper/lower leg's reach, lands on the nearest point of the workspace boundary."""
    x, y, z = feet[..., 0], feet[..., 1], feet[..., 2]
    r_yz = np.hypot(y, z)
    # Degenerate target on the abduction axis: push it straight down.
    on_axis = r_yz < 1e-12
    z = np.where(on_axis, -1.0, z)
    y = np.where(on_axis, 0.0, y)
    r_yz = np.where(on_axis, 1.0, r_yz)
    # Leg-plane depth below the hip (>= 0); a target inside the offset circle gets depth 0.
    depth = np.sqrt(np.maximum(r_yz * r_yz - _D * _D, 0.0))
    q0 = np.arctan2(z, y) - np.arctan2(-depth, sides * _D)
    q0 = (q0 + np.pi) % (2.0 * np.pi) - np.pi
    # Sagittal plane: (x, -depth), radially clamped into the reachable annulus.
    reach = np.hypot(x, depth)
    too_close = reach < 1e-12
    xs = np.where(too_close, 0.0, x)
    zs = np.where(too_close, -1.0, -depth)
    reach = np.where(too_close, 1.0, reach)
    clamped = np.clip(reach, REACH_MIN, REACH_MAX)
    xs, zs = xs * clamped / reach, zs * clamped / reach
    cos_knee = (clamped * clamped - _L1 * _L1 - _L2 * _L2) / (2.0 * _L1 * _L2)
    q2 = -np.arccos(np.clip(cos_knee, -1.0, 1.0))
    q1 = np.arctan2(xs, zs) - np.arctan2(-_L2 * np.sin(q2), -_L1 - _L2 * np.cos(q2))
    q1 = (q1 + np.pi) % (2.0 * np.pi) - np.pi
    return np.stack([q0, q1, q2], axis=-1)


def body_to_hip(feet_body: np.ndarray) -> np.ndarray:
    """Foot positions (4, 3) in the body frame -> in each leg's hip frame."""
    return feet_body - _HIPS


def hip_to_body(feet_hip: np.ndarray) -> np.ndarray:
    """Foot positions (4, 3) in each leg's hip frame -> in the body frame."""
    return feet_hip + _HIPS


def stand_feet() -> np.ndarray:
    """Foot positions (4, 3, hip frames) of the stand pose."""
    return np.stack([spec.stand_foot_position(leg) for leg in range(len(spec.LEG_NAMES))])


def stand_angles() -> np.ndarray:
    """The 12 joint angles of the stand pose, leg-major (FL q0 q1 q2, FR ..., BL ..., BR ...)."""
    return leg_ik(stand_feet()).reshape(-1)
