"""Leg kinematics of the SpotMicro.

Joint convention (see spec): q0 abduction about the hip-frame x axis, q1 hip pitch and q2 knee
about the leg-plane y axis. A foot position is the foot sphere's centre in the hip frame.

    foot = Rx(q0) @ ( sagittal(q1, q2) + [0, side*SHOULDER_OFFSET, 0] )
    sagittal(q1, q2) = -L1*[sin q1, 0, cos q1] - L2*[sin(q1+q2), 0, cos(q1+q2)]

Inverse kinematics picks the knee-backwards branch (q2 <= 0) and the foot below the hip. Targets
outside the workspace are projected onto its boundary, so IK never returns NaN: a policy's
residuals can push a target anywhere and the robot still gets a valid command.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from spotbench.robot import spec

_SIDES = np.array([spec.leg_side(leg) for leg in range(len(spec.LEG_NAMES))])
_SIDE_LIST = _SIDES.tolist()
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


def leg_ik(foot: Sequence[float], side: float) -> tuple[float, float, float]:
    """Joint angles (q0, q1, q2) that put one foot (x, y, z in its hip frame) where asked, or as
    near as the leg reaches: a target closer to the abduction axis than the shoulder offset, or
    out of the upper/lower leg's reach, lands on the nearest point of the workspace boundary.

    Scalar math on purpose: it runs every control step (here and on the robot's Raspberry Pi),
    where plain floats are several times faster than numpy on 3-vectors."""
    x, y, z = float(foot[0]), float(foot[1]), float(foot[2])
    r_yz = math.hypot(y, z)
    if r_yz < 1e-12:  # on the abduction axis: push the target straight down
        y, z, r_yz = 0.0, -1.0, 1.0
    # Depth of the foot below the hip in the leg plane; inside the offset circle it is 0.
    depth = math.sqrt(max(r_yz * r_yz - _D * _D, 0.0))
    q0 = _wrap(math.atan2(z, y) - math.atan2(-depth, side * _D))
    # Sagittal plane: (x, -depth), radially clamped into the reachable annulus.
    reach = math.hypot(x, depth)
    if reach < 1e-12:
        xs, zs, reach = 0.0, -1.0, 1.0
    else:
        xs, zs = x, -depth
    clamped = min(max(reach, REACH_MIN), REACH_MAX)
    xs, zs = xs * clamped / reach, zs * clamped / reach
    cos_knee = (clamped * clamped - _L1 * _L1 - _L2 * _L2) / (2.0 * _L1 * _L2)
    q2 = -math.acos(min(max(cos_knee, -1.0), 1.0))
    q1 = _wrap(math.atan2(xs, zs) - math.atan2(-_L2 * math.sin(q2), -_L1 - _L2 * math.cos(q2)))
    return q0, q1, q2


def legs_ik(feet: np.ndarray) -> np.ndarray:
    """The 12 joint angles (leg-major) for four foot targets (4, 3) in their hip frames."""
    angles: list[float] = []
    for foot, side in zip(feet.tolist(), _SIDE_LIST):
        angles.extend(leg_ik(foot, side))
    return np.array(angles)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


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
    return legs_ik(stand_feet())
