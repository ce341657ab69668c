"""What every engine's world reads at one instant (RobotState), and the contact-point slip that
feeds the reward, the contact observation and the metrics: engine-free, so that PyBullet
(spotbench.sim.world) and MuJoCo (spotbench.sim.mujoco_world) report the same quantities."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RobotState:
    """Everything read from the simulator at one instant, in one pass (world frame unless said)."""

    position: np.ndarray
    """Base position (3)."""
    orientation: np.ndarray
    """Base quaternion (x y z w)."""
    rotation: np.ndarray
    """Body-to-world rotation matrix (3, 3)."""
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    joint_angles: np.ndarray
    """(12), leg-major."""
    joint_speeds: np.ndarray
    foot_contact: np.ndarray
    """(4) bool: the foot presses on the ground (positive normal force)."""
    foot_slip: np.ndarray
    """(4) tangential speed of each pressing foot's contact point, v + w x r (m/s); 0 in the air.
    A foot that rolls without sliding has none."""
    body_contact: bool
    """The body (base link) touches the ground (a fall)."""


def contact_slip_speed(
    centre: Sequence[float],
    velocity: Sequence[float],
    angular_velocity: Sequence[float],
    point: Sequence[float],
    normal: Sequence[float],
) -> float:
    """Tangential speed of a body's material point at `point` (world), for a body whose centre of
    mass at `centre` moves with `velocity` and `angular_velocity`: |v_t| of v + w x r, r = point -
    centre, with the component along the contact normal removed. A rolling foot's contact point
    is at rest; its centre is not."""
    v, w = velocity, angular_velocity
    r = [point[k] - centre[k] for k in range(3)]
    vc = [v[0] + w[1] * r[2] - w[2] * r[1], v[1] + w[2] * r[0] - w[0] * r[2], v[2] + w[0] * r[1] - w[1] * r[0]]
    along = vc[0] * normal[0] + vc[1] * normal[1] + vc[2] * normal[2]
    return sum((vc[k] - along * normal[k]) ** 2 for k in range(3)) ** 0.5
