"""The IMU as the policy reads it: the chip's readings turned into the body frame (the mounting),
the gyro's zero-rate offset removed (calibrated at rest), and roll and pitch from the attitude
filter, in the order and units of the simulated IMU (spotbench.sim.sensors): roll, pitch (rad),
body rates x y z (rad/s), specific force x y z (m/s^2, +9.81 along z at rest)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spotbench.deploy.attitude import TiltFilter
from spotbench.deploy.clock import Clock, sleep_for
from spotbench.deploy.i2c import HardwareError, I2CBus, Silence
from spotbench.deploy.mpu6050 import Mpu6050

CALIBRATION_SAMPLES = 100
CALIBRATION_INTERVAL_S = 0.01
"""1 s at rest: 100 readings 10 ms apart, about one per output of the chip's 20 Hz low-pass, so
the mean's error is the chip's rate noise over sqrt(100)."""
MAX_REST_SPREAD = 0.05
"""rad/s: a gyro axis whose readings spread (standard deviation) more than this during the
calibration was not at rest (an MPU-6050 at rest spreads ~0.001 rad/s, the simulator 0.01)."""


@dataclass(frozen=True)
class ImuReading:
    raw: np.ndarray
    """(7,) the chip's counts: accel x y z, temperature, gyro x y z (chip axes)."""
    gyro: np.ndarray
    """(3,) body rates, rad/s, calibrated offset removed."""
    accel: np.ndarray
    """(3,) body-frame specific force, m/s^2."""
    roll: float
    pitch: float

    def values(self) -> np.ndarray:
        """(8,) what Controller.observation takes as `imu`."""
        return np.concatenate([[self.roll, self.pitch], self.gyro, self.accel])


class BodyImu:
    """An Mpu6050 mounted on the body with `mount` (chip -> body rotation, spotbench.deploy.mounting)."""

    def __init__(self, chip: Mpu6050, mount: np.ndarray, dt: float) -> None:
        self.chip, self.mount = chip, mount
        self.filter = TiltFilter(dt)
        self.gyro_bias = np.zeros(3)
        self.rest: ImuReading | None = None
        """The calibration's reading at rest (its last counts, no rate, the mean specific force):
        what stands in for a first read that fails."""
        self._last_raw = np.zeros(7)

    @classmethod
    def start(
        cls, bus: I2CBus, mount: np.ndarray, clock: Clock, dt: float, address: int, bus_number: int | None = None
    ) -> BodyImu:
        """Find and configure the chip at `address` (Mpu6050.start, its waits on `clock`), the one
        way `robot run`, its dry run and `robot level` all start the IMU."""
        chip = Mpu6050(bus, address, bus_number, sleep=lambda s: sleep_for(clock, s))
        chip.start()
        return cls(chip, mount, dt)

    def _body(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sample = self.chip.read()
        return sample.raw, self.mount @ sample.gyro, self.mount @ sample.accel

    def at_rest(self, clock: Clock, samples: int, during: str, advice: str) -> tuple[np.ndarray, np.ndarray]:
        """`samples` body-frame readings CALIBRATION_INTERVAL_S apart: (samples, 3) rates and
        specific forces. A read that fails is tried again at the next interval, for up to
        MAX_SILENCE_S of failures in a row (spotbench.deploy.i2c). A gyro axis spreading more
        than MAX_REST_SPREAD means the robot moved `during` the measurement, which is refused
        (one line ending in `advice`)."""
        gyros: list[np.ndarray] = []
        accels: list[np.ndarray] = []
        start, attempt, silence = clock.now(), 0, Silence()
        while len(gyros) < samples:
            due = start + attempt * CALIBRATION_INTERVAL_S
            clock.sleep_until(due)
            attempt += 1
            try:
                raw, gyro, accel = self._body()
            except HardwareError as exc:
                if silence.failed(due, clock.now()):
                    raise HardwareError(f"{exc} during {during}, for {silence.lasted(clock.now()):.2f} s") from None
                continue
            silence.through()
            self._last_raw = raw
            gyros.append(gyro)
            accels.append(accel)
        spread = float(np.std(gyros, axis=0).max())
        if spread > MAX_REST_SPREAD:
            raise HardwareError(
                f"the robot moved during {during} (rates spread {spread:.3f} rad/s, more than "
                f"{MAX_REST_SPREAD}): {advice}"
            )
        return np.array(gyros), np.array(accels)

    def calibrate(self, clock: Clock) -> tuple[float, float]:
        """Measure the gyro's offset with the robot at rest and start the filter from the mean
        specific force; returns roll and pitch at rest. A robot that moved is refused."""
        gyros, accels = self.at_rest(clock, CALIBRATION_SAMPLES, "the gyro calibration", "start it lying still")
        self.gyro_bias = np.mean(gyros, axis=0)
        accel = np.mean(accels, axis=0)
        roll, pitch = self.filter.reset(accel)
        self.rest = ImuReading(self._last_raw, np.zeros(3), accel, roll, pitch)
        return roll, pitch

    def read(self, elapsed: float | None = None) -> ImuReading:
        """One burst, in the body frame, the filter moved on by `elapsed` s (default: one control
        step; more when reads before it failed)."""
        raw, gyro, accel = self._body()
        gyro = gyro - self.gyro_bias
        roll, pitch = self.filter.update(gyro, accel, elapsed)
        return ImuReading(raw, gyro, accel, roll, pitch)
