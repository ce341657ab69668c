"""The poses the robot moves between outside the policy, and the timed blend between two poses.

The rest pose is a crouch: every foot under its hip, as in the stand pose, but REST_FOOT_HEIGHT
below the hip axis instead of spotbench.robot.spec.STAND_FOOT_HEIGHT, the knees well inside their
limit. The robot stands up from it and sits down into it; released there, it settles onto its
belly from a few centimetres. Hobby servos report no position, so the first command of a stand-up
is the rest pose itself: the servos go there at full speed from wherever the legs lie.
"""

from __future__ import annotations

import math

import numpy as np

from spotbench.robot.kinematics import legs_ik, stand_feet

REST_FOOT_HEIGHT = 0.09
"""m below the hip axis: knees at -2.39 rad (limit -2.6), body centre ~0.10 m above the ground."""
STAND_SECONDS = 2.0
SIT_SECONDS = 1.5


def stand_pose() -> np.ndarray:
    """(12,) joint angles of the stand pose: every foot under its hip at the stand height (the
    pose a walk starts from; Controller.reset's first targets)."""
    return legs_ik(stand_feet())


def rest_pose() -> np.ndarray:
    """(12,) joint angles of the rest pose."""
    feet = stand_feet()
    feet[:, 2] = -REST_FOOT_HEIGHT
    return legs_ik(feet)


def blend(start: np.ndarray, end: np.ndarray, fraction: float) -> np.ndarray:
    """Joint angles `fraction` (0-1) of the way from `start` to `end` on a cosine profile, which
    starts and ends at zero speed (the servos are not jerked at either end)."""
    s = 0.5 - 0.5 * math.cos(math.pi * min(max(fraction, 0.0), 1.0))
    return start + (end - start) * s
