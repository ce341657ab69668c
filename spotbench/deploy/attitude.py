"""Roll and pitch from a gyro and an accelerometer: a complementary filter on the direction of
"up" seen from the body, which is all that roll and pitch depend on.

Roll and pitch in the simulator's convention (ZYX Euler angles, spotbench.sim.sensors.roll_pitch)
are functions of the world's z axis in body coordinates, u = R^T e_z (the last row of the
body-to-world rotation R): roll = atan2(u_y, u_z), pitch = asin(-u_x). Yaw never enters, so the
filter needs no magnetometer and has no heading to drift.

Each step, u is turned by the gyro's rate over the step (as an exact rotation), then pulled
toward the specific force over g by the gain k = dt / (TIME_CONSTANT_S + dt), and renormalised:
the gyro decides what changes faster than the time constant, the accelerometer what changes
slower. The driver sets the chip's low-pass to ~20 Hz (spotbench.deploy.mpu6050), so each reading
is close to the mean over the 20 ms control period, which is what a rate integrated over that
period needs; an unfiltered, instantaneous rate sampled at 50 Hz aliases the gait's vibration
and drifts by a tenth of a radian within seconds.

While the robot walks, the feet's impacts and the body's sway add linear acceleration to the
specific force. Its mean over a gait cycle points along up, but only as a vector: normalising
each reading first weighs the light phases of the cycle more than the heavy ones and tilts the
result (by 0.05 rad of pitch on the simulated trot), so the reading is divided by g, not by its
own length. The time constant averages the rest out; TIME_CONSTANT_S = 2 s (k = 0.0099 at 50 Hz)
measured best on simulated walking, where it tracks the simulator's roll and pitch to under
0.01 rad RMS (tests/test_robot_runtime.py; numbers in docs/robot.md). The price of a long time
constant is a slow correction of a gyro bias left after calibration: 0.001 rad/s of it leaves
0.002 rad.
"""

from __future__ import annotations

import math

import numpy as np

from spotbench.robot.spec import GRAVITY

TIME_CONSTANT_S = 2.0


def roll_pitch_of_up(up: np.ndarray) -> tuple[float, float]:
    """ZYX roll and pitch from the unit up vector in body coordinates."""
    return math.atan2(up[1], up[2]), math.asin(min(max(-float(up[0]), -1.0), 1.0))


def rotate(vector: np.ndarray, rotation_vector: np.ndarray) -> np.ndarray:
    """`vector` turned by the rotation vector (axis times angle, rad): Rodrigues' formula."""
    angle = float(np.linalg.norm(rotation_vector))
    if angle < 1e-12:
        return vector.copy()
    k = rotation_vector / angle
    c, s = math.cos(angle), math.sin(angle)
    return vector * c + np.cross(k, vector) * s + k * float(k @ vector) * (1.0 - c)


class TiltFilter:
    """The complementary filter; `reset` from a reading at rest, then `update` once per step."""

    def __init__(self, dt: float, time_constant: float = TIME_CONSTANT_S) -> None:
        self.dt, self.time_constant = dt, time_constant
        self.gain = dt / (time_constant + dt)
        self.up = np.array([0.0, 0.0, 1.0])

    def reset(self, accel: np.ndarray) -> tuple[float, float]:
        """Start from the accelerometer's direction (the robot at rest)."""
        norm = float(np.linalg.norm(accel))
        if norm < 1e-6:
            raise ValueError("the accelerometer reads no gravity: the IMU cannot be at rest")
        self.up = np.asarray(accel, dtype=float) / norm
        return self.roll_pitch

    def update(self, gyro: np.ndarray, accel: np.ndarray, elapsed: float | None = None) -> tuple[float, float]:
        """Advance by `elapsed` s (default: one step of `dt`; more after readings that failed)
        with body-frame rate (rad/s) and specific force (m/s^2)."""
        dt = self.dt if elapsed is None else elapsed
        gain = self.gain if elapsed is None else dt / (self.time_constant + dt)
        # A vector fixed in the world turns the other way in a body turning at w: du/dt = -w x u.
        up = rotate(self.up, -np.asarray(gyro, dtype=float) * dt)
        up = (1.0 - gain) * up + gain * np.asarray(accel, dtype=float) / GRAVITY
        self.up = up / np.linalg.norm(up)
        return self.roll_pitch

    @property
    def roll_pitch(self) -> tuple[float, float]:
        return roll_pitch_of_up(self.up)
