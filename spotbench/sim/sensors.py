"""Sensor models: the IMU and the foot contact switches of a SpotMicro, with their noise.

Levels (per control-rate reading; an MPU-6050 class IMU behind the Pi, switches in the feet):
- roll, pitch: white noise 0.01 rad (0.6 deg), what the IMU's on-chip fusion gives while walking.
- gyro: white noise 0.01 rad/s and a bias drawn per episode, N(0, 0.02 rad/s) per axis: the
  MPU-6050's zero-rate offset before calibration is up to a few deg/s.
- accelerometer: white noise 0.05 m/s^2 (400 ug/sqrt(Hz) over its 40 Hz band, plus vibration)
  and a bias per episode, N(0, 0.1 m/s^2) per axis (the datasheet's +-60 mg zero-g offset).
- contact switches: each reading is flipped with probability 0.02 (bounce, a light touch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from spotbench.fused import transpose_times
from spotbench.robot import spec

GRAVITY = np.array([0.0, 0.0, -spec.GRAVITY])


@dataclass(frozen=True)
class NoiseConfig:
    """Standard deviations (and flip probability) of the sensor models; all zero = ideal sensors."""

    attitude: float = 0.01
    gyro: float = 0.01
    gyro_bias: float = 0.02
    accel: float = 0.05
    accel_bias: float = 0.1
    contact_flip: float = 0.02

    @classmethod
    def ideal(cls) -> NoiseConfig:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def roll_pitch(rotation: np.ndarray) -> tuple[float, float]:
    """Roll and pitch (ZYX Euler) of a body-to-world rotation matrix."""
    r20, r21, r22 = rotation[2].tolist()
    return math.atan2(r21, r22), math.asin(min(max(-r20, -1.0), 1.0))


class Imu:
    """Body-mounted IMU at the body's centre. The accelerometer reads specific force (what a real
    one reads: +9.81 m/s^2 up at rest), from the body's world acceleration over a control step."""

    def __init__(self, noise: NoiseConfig) -> None:
        self.noise = noise
        self.gyro_bias = np.zeros(3)
        self.accel_bias = np.zeros(3)
        self._scale = np.array([noise.attitude] * 2 + [noise.gyro] * 3 + [noise.accel] * 3)

    def reset(self, rng: np.random.Generator) -> None:
        """Draw this episode's biases."""
        self.gyro_bias = rng.normal(0.0, self.noise.gyro_bias, 3) if self.noise.gyro_bias else np.zeros(3)
        self.accel_bias = rng.normal(0.0, self.noise.accel_bias, 3) if self.noise.accel_bias else np.zeros(3)

    def read(
        self,
        rotation: np.ndarray,
        angular_velocity: np.ndarray,
        linear_acceleration: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """[roll, pitch, gyro x y z (rad/s, body frame), accel x y z (m/s^2, body frame)]."""
        white = rng.standard_normal(8)
        out = np.empty(8)
        out[0:2] = roll_pitch(rotation)
        out[2:5] = transpose_times(rotation, angular_velocity) + self.gyro_bias  # rotation.T @ w, on any CPU
        out[5:8] = transpose_times(rotation, linear_acceleration - GRAVITY) + self.accel_bias
        white *= self._scale
        out += white
        return out


def read_contacts(true_contacts: np.ndarray, flip_probability: float, rng: np.random.Generator) -> np.ndarray:
    """Contact switch readings (0/1 floats): the true flags, each flipped with the given chance."""
    flips = rng.random(true_contacts.shape[0]) < flip_probability
    return np.logical_xor(true_contacts, flips).astype(float)
