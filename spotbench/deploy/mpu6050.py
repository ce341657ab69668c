"""An InvenSense MPU-6050-class IMU on I2C, written from its register map (MPU-6000/6050 Register
Map and Descriptions, rev. 4.2). It has not been run on a robot.

Configuration, chosen to read what the simulated IMU reads:
- PWR_MGMT_1 (0x6B): DEVICE_RESET (0x80), 100 ms for the reset, then 0x01: awake (SLEEP cleared),
  clocked from the X gyro's PLL, which the datasheet recommends over the internal oscillator.
- CONFIG (0x1A) DLPF_CFG = 4: accelerometer 21 Hz, gyro 20 Hz bandwidth, 8.5 / 8.3 ms delay,
  sampled internally at 1 kHz (SMPLRT_DIV = 0). That is close to the mean over one 20 ms control
  period (a 20 ms moving average has its -3 dB point at 22 Hz and a 10 ms delay), which is what
  the attitude filter integrates (spotbench.deploy.attitude) and what the simulator's
  accelerometer reads (the mean acceleration over the control step). MPU-6500-class chips take
  the accelerometer's low-pass separately: ACCEL_CONFIG2 (0x1D) A_DLPF_CFG = 4 (~20 Hz); on an
  MPU-6050, 0x1D is not written.
- GYRO_CONFIG (0x1B) FS_SEL = 3: +-2000 deg/s, 16.4 LSB per deg/s (0.0011 rad/s per count);
  ACCEL_CONFIG (0x1C) AFS_SEL = 3: +-16 g, 2048 LSB per g (0.0048 m/s^2 per count). These are the
  full scales the training's observation saturates at (envs/spot_env.py GYRO_FULL_SCALE,
  ACCEL_FULL_SCALE, recorded in controller.json's bounds), with counts finer than the simulator's
  noise (0.01 rad/s, 0.05 m/s^2).
- One burst read per step of the 14 registers 0x3B-0x48: ACCEL X, Y, Z, TEMP, GYRO X, Y, Z, each
  big-endian two's complement, high byte first; the burst makes the seven values one sample.

WHO_AM_I (0x75) accepted: 0x68 MPU-6050 (whatever AD0 is), 0x70 MPU-6500, 0x71 MPU-9250,
0x73 MPU-9255; all four keep the registers used here at these addresses and meanings.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from spotbench.deploy.i2c import HardwareError, I2CBus
from spotbench.robot.spec import GRAVITY

DEFAULT_ADDRESS = 0x68
"""AD0 low; AD0 high gives 0x69."""
SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG, ACCEL_CONFIG2 = 0x19, 0x1A, 0x1B, 0x1C, 0x1D
ACCEL_XOUT_H, PWR_MGMT_1, WHO_AM_I = 0x3B, 0x6B, 0x75
BURST_LENGTH = 14
DEVICE_RESET, SLEEP, CLKSEL_PLL_X = 0x80, 0x40, 0x01
RESET_S = 0.1
"""The datasheet's wait after DEVICE_RESET before the registers can be written."""
DLPF_CFG = 4
FS_SEL = AFS_SEL = 3
"""Bits 4:3 of GYRO_CONFIG and ACCEL_CONFIG: the largest ranges, +-2000 deg/s and +-16 g."""
GYRO_LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4)
ACCEL_LSB_PER_G = (16384.0, 8192.0, 4096.0, 2048.0)
"""LSB sensitivity by FS_SEL / AFS_SEL (register map 4.19 and 4.17)."""
CHIPS = {0x68: "MPU-6050", 0x70: "MPU-6500", 0x71: "MPU-9250", 0x73: "MPU-9255"}


def gyro_counts_per_rad_s(fs_sel: int) -> float:
    return GYRO_LSB_PER_DPS[fs_sel] * 180.0 / math.pi


def accel_counts_per_m_s2(afs_sel: int) -> float:
    """Counts per m/s^2 of specific force: the chip counts in g, here the 9.81 m/s^2 the
    simulator's accelerometer reads at rest (spotbench.robot.spec.GRAVITY)."""
    return ACCEL_LSB_PER_G[afs_sel] / GRAVITY


def decode_burst(data: list[int]) -> np.ndarray:
    """(7,) int counts from the 14 bytes at 0x3B: accel x y z, temperature, gyro x y z."""
    if len(data) != BURST_LENGTH:
        raise HardwareError(f"the IMU returned {len(data)} bytes for a {BURST_LENGTH}-byte burst read")
    return np.frombuffer(bytes(data), dtype=">i2").astype(np.int64)


@dataclass(frozen=True)
class Sample:
    """One burst read: the raw counts and the chip-frame values in SI units."""

    raw: np.ndarray
    """(7,) counts: accel x y z, temperature, gyro x y z."""
    gyro: np.ndarray
    """(3,) rad/s, chip axes."""
    accel: np.ndarray
    """(3,) m/s^2 specific force, chip axes (+9.81 along the axis pointing up, at rest)."""


class Mpu6050:
    """The driver: `start` checks WHO_AM_I and configures the chip; `read` is one burst."""

    def __init__(
        self,
        bus: I2CBus,
        address: int = DEFAULT_ADDRESS,
        bus_number: int | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.bus, self.address = bus, address
        self._where = f"0x{address:02x}" + (f" on I2C bus {bus_number}" if bus_number is not None else "")
        self._sleep = sleep
        self._gyro_scale = 1.0 / gyro_counts_per_rad_s(FS_SEL)
        self._accel_scale = 1.0 / accel_counts_per_m_s2(AFS_SEL)
        self.chip = ""

    def start(self) -> str:
        """Identify, reset, wake and configure the chip; returns its name. A chip that does not
        answer, or answers as another chip, is a HardwareError of one line."""
        try:
            who = self.bus.read_byte_data(self.address, WHO_AM_I)
        except OSError as exc:
            raise HardwareError(
                f"no IMU answered at {self._where} ({exc.strerror or exc}): check the wiring (SDA, SCL, 3.3 V, GND) "
                "and the address (0x69 with AD0 high; --imu-address)"
            ) from None
        if who not in CHIPS:
            accepted = ", ".join(f"0x{k:02x} {v}" for k, v in CHIPS.items())
            raise HardwareError(
                f"the chip at {self._where} answered WHO_AM_I 0x{who:02x}, not an MPU-6050-class IMU "
                f"(accepted: {accepted})"
            )
        self.chip = CHIPS[who]
        write = self.bus.write_byte_data
        write(self.address, PWR_MGMT_1, DEVICE_RESET)
        self._sleep(RESET_S)
        write(self.address, PWR_MGMT_1, CLKSEL_PLL_X)
        wanted = {SMPLRT_DIV: 0, CONFIG: DLPF_CFG, GYRO_CONFIG: FS_SEL << 3, ACCEL_CONFIG: AFS_SEL << 3}
        if who != 0x68:
            wanted[ACCEL_CONFIG2] = DLPF_CFG
        for register, value in wanted.items():
            write(self.address, register, value)
        for register, value in {PWR_MGMT_1: CLKSEL_PLL_X, **wanted}.items():
            got = self.bus.read_byte_data(self.address, register)
            if got != value:
                raise HardwareError(
                    f"the {self.chip} at {self._where} did not take its configuration: register 0x{register:02x} "
                    f"reads 0x{got:02x}, 0x{value:02x} was written"
                )
        return self.chip

    def read(self) -> Sample:
        """One 14-byte burst from ACCEL_XOUT_H, scaled by the ranges `start` set."""
        try:
            data = self.bus.read_i2c_block_data(self.address, ACCEL_XOUT_H, BURST_LENGTH)
        except OSError as exc:
            raise HardwareError(
                f"the {self.chip or 'IMU'} at {self._where} stopped answering ({exc.strerror or exc})"
            ) from None
        raw = decode_burst(data)
        return Sample(raw, raw[4:7] * self._gyro_scale, raw[0:3] * self._accel_scale)
