"""The robot's own loop (spotbench.deploy.runtime.run, unchanged) against the simulator, through
emulated I2C hardware: `spotbench robot sim`, and the tests of the robot side end to end.

- EmulatedBus stands in for smbus2.SMBus: chips by address, OSError (errno 121, what smbus2 raises
  on a Raspberry Pi) for an address where none is, and the bus's transfer time (9 clocks a byte at
  `bus_hz`, 100 kHz as a Pi runs it unless told otherwise) charged to the simulated clock, so the
  loop's timing is that of the real bus. With BusFaults, transfers also fail as on a noisy bus:
  the repeated ones at random, and every one to a chip during its outage.
- EmulatedPca9685 decodes register writes as the chip does (datasheet rev. 4): single-byte writes
  and block writes (auto-incrementing with MODE1's AI bit, into one register without it),
  PRE_SCALE taken only while MODE1's SLEEP bit is set, no outputs while asleep, RESTART cleared by
  writing it, LEDn_ON/OFF counts, the full-on and full-off bits, the ALL_LED registers. Pulses
  become joint targets through the calibration's inverse, and go to the simulated servos.
- EmulatedMpu6050 encodes the simulated IMU (its noise and biases, spotbench.sim.sensors) into
  the data registers at the ranges the driver wrote into GYRO_CONFIG and ACCEL_CONFIG, in the chip
  axes of the mounting, as big-endian two's complement; WHO_AM_I, sleep and DEVICE_RESET as the
  chip. Its rates are the body's mean rate over the time since the previous physics advance (the
  rotation it turned through over that time), what the ~20 Hz low-pass the driver selects gives
  at the 50 Hz control rate; its specific force, like the simulator's accelerometer, the mean
  acceleration over that time.
- SimClock is the loop's clock: sleeping steps the physics; time passes by the physics step and
  the bus transfers, never by the wall clock (except with `real_time`, for PyBullet's window).

`rehearse` runs `robot run` (or, with `dry_run`, its dry run), optionally with a level rotation
(`level`, what `robot run` applies from an export's imu.json); `rehearse_level` runs `robot level`
(spotbench.deploy.level.calibrate, unchanged) on the simulated robot resting in the rest pose on
the ground. A chip glued a few degrees off is `chip_mount=rotation_matrix(...) @ mount`: the
emulated chip then sits turned by that small rotation from where the mount says.

A steering export takes its commands from the same sources as `robot run`
(spotbench.deploy.operator: `source`): a fixed command, a timed sequence, a gamepad on a FIFO or
pty that a test or a script feeds with joystick events, a keyboard on a terminal. A source a
person drives (`live`) runs the simulation in real time, so that keys and sticks act as they
would on the robot. Rehearsal.path has the simulated body's planar pose at every tick, for the
heading a turn achieved and the way a sideways step went.

Commands act on the servos from the start of the tick whose writes sent them: the bus time is in
the loop's timing, not in the servos' delay. After the release the simulated servos keep their
last target (the simulator has no limp servo); the rehearsal ends there.
"""

from __future__ import annotations

import errno
import math
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from spotbench.deploy import level as imu_level
from spotbench.deploy import mpu6050 as mpu
from spotbench.deploy import pca9685 as pca
from spotbench.deploy import poses
from spotbench.deploy.calibration import Calibration
from spotbench.deploy.controller import Controller
from spotbench.deploy.imu import CALIBRATION_SAMPLES
from spotbench.deploy.mounting import DEFAULT_MOUNT, parse_mount
from spotbench.deploy.operator import CommandSource
from spotbench.deploy.runtime import RunOptions, RunResult, run, termination_tilt
from spotbench.deploy.runtime import dry_run as run_dry
from spotbench.deploy.steplog import WALK, StepLog
from spotbench.envs.spot_env import SpotMicroEnv, has_fallen
from spotbench.evaluate.watch import check_display, from_controller
from spotbench.robot import spec
from spotbench.robot.kinematics import hip_to_body, stand_feet
from spotbench.sim.sensors import read_contacts, roll_pitch

DEFAULT_BUS_HZ = 100_000
"""The Raspberry Pi's I2C clock unless /boot/config.txt sets i2c_arm_baudrate."""
BITS_PER_BYTE = 9
"""Eight data bits and the acknowledge."""
TIP_OVER_RAD = 1.2
"""How far `robot sim --tip-over-at` rolls the body: past the 0.7 rad fall limit, onto its side."""
SPAWN_CLEARANCE = 0.003
"""m between the feet and the ground at the spawn, as SpotMicroEnv.reset leaves."""
LEVEL_SETTLE_S = 0.5
"""s `rehearse_level` waits after the spawn, for the 3 mm drop onto the feet to die out, as one
sets a robot down before starting `robot level`."""


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Axis times angle (rad) of a rotation matrix (the inverse of Rodrigues' formula)."""
    cos = min(max((float(np.trace(rotation)) - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(cos)
    skew = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    if angle < 1e-9:
        return 0.5 * skew
    return skew * (angle / (2.0 * math.sin(angle)))


def rotation_matrix(vector: Sequence[float] | np.ndarray) -> np.ndarray:
    """The rotation matrix of axis times angle (rad): Rodrigues' formula, e.g. a chip's small
    misalignment for `chip_mount`."""
    v = np.asarray(vector, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * skew + (1.0 - math.cos(angle)) * skew @ skew


class Device:
    """A chip on the emulated bus: its registers as the bus reaches them."""

    def read(self, register: int, length: int) -> list[int]:
        raise NotImplementedError

    def write(self, register: int, data: Sequence[int]) -> None:
        raise NotImplementedError


@dataclass(frozen=True)
class BusFaults:
    """Transfers that fail with errno 121, as on a Pi whose bus a servo's current spike or a weak
    pull-up disturbs: each block transfer (the loop's repeated kind: the IMU's burst reads, the
    PCA9685's pulse writes; the set-up's byte transfers are spared) with chance `rate`, drawn
    from `seed`; and every transfer to a chip during one of its `outages`, (address, from, to) in
    s of simulated time."""

    rate: float = 0.0
    seed: int = 0
    outages: tuple[tuple[int, float, float], ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.rate < 1.0:
            raise ValueError(f"an I2C error rate is a chance per transfer in [0, 1), got {self.rate}")


class EmulatedBus:
    """An smbus2.SMBus stand-in holding emulated chips (module docstring)."""

    def __init__(
        self,
        devices: dict[int, Device],
        clock: SimClock | None = None,
        bus_hz: float = DEFAULT_BUS_HZ,
        faults: BusFaults | None = None,
    ):
        self.devices, self.clock, self.bus_hz = devices, clock, bus_hz
        self.faults = BusFaults() if faults is None else faults
        self._rng = np.random.default_rng(self.faults.seed)

    def _device(self, address: int, payload: int, read: bool, block: bool = False) -> Device:
        if self.clock is not None:  # address (+ register, + a repeated start and address to read) + payload
            self.clock.charge(BITS_PER_BYTE * (payload + (3 if read else 2)) / self.bus_hz)
        device = self.devices.get(address)
        if device is None or self._fails(address, block):
            raise OSError(errno.EREMOTEIO, "Remote I/O error")
        return device

    def _fails(self, address: int, block: bool) -> bool:
        f = self.faults
        now = self.clock.now() if self.clock is not None else 0.0
        if any(a == address and start <= now < end for a, start, end in f.outages):
            return True
        return block and f.rate > 0.0 and bool(self._rng.random() < f.rate)

    def read_byte_data(self, i2c_addr: int, register: int) -> int:
        return self._device(i2c_addr, 1, True).read(register, 1)[0]

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> None:
        self._device(i2c_addr, 1, False).write(register, [value])

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]:
        return self._device(i2c_addr, length, True, block=True).read(register, length)

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int]) -> None:
        self._device(i2c_addr, len(data), False, block=True).write(register, list(data))


class EmulatedPca9685(Device):
    """The PCA9685's registers and what its outputs do (module docstring)."""

    ALL_LED_ON_L = 0xFA

    def __init__(self, oscillator_hz: float = pca.OSCILLATOR_HZ) -> None:
        self.oscillator_hz = oscillator_hz
        self.registers = bytearray(256)
        self.registers[pca.MODE1] = pca.SLEEP | pca.ALLCALL  # power-on: asleep, ALLCALL
        self.registers[pca.MODE2] = pca.OUTDRV
        self.registers[pca.PRE_SCALE] = 0x1E  # 200 Hz
        for channel in range(16):
            self.registers[pca.LED0_ON_L + 4 * channel + 3] = pca.FULL  # every output full-off
        self.registers[pca.ALL_LED_OFF_H] = pca.FULL
        self.oe_high = False
        """The OE pin (active low) high: outputs disabled, as MODE2's OUTNE bits say (datasheet
        7.3.2): low for 00, as the driver sets them."""

    @property
    def asleep(self) -> bool:
        return bool(self.registers[pca.MODE1] & pca.SLEEP)

    def read(self, register: int, length: int) -> list[int]:
        step = 1 if self.registers[pca.MODE1] & pca.AI else 0
        return [self.registers[(register + i * step) & 0xFF] for i in range(length)]

    def write(self, register: int, data: Sequence[int]) -> None:
        step = 1 if self.registers[pca.MODE1] & pca.AI else 0
        for i, value in enumerate(data):
            self._write_one((register + i * step) & 0xFF, int(value) & 0xFF)

    def _write_one(self, register: int, value: int) -> None:
        if register == pca.PRE_SCALE and not self.asleep:
            return  # "writes to PRE_SCALE register are blocked when SLEEP bit is logic 0"
        if register == pca.MODE1:
            value &= ~pca.RESTART  # writing 1 restarts the channels and clears the bit
        if self.ALL_LED_ON_L <= register <= pca.ALL_LED_OFF_H:
            for channel in range(16):
                self.registers[pca.LED0_ON_L + 4 * channel + register - self.ALL_LED_ON_L] = value
        self.registers[register] = value

    @property
    def frequency_hz(self) -> float:
        return self.oscillator_hz / (pca.COUNTS * (self.registers[pca.PRE_SCALE] + 1))

    def pulse_us(self, channel: int) -> float:
        """The channel's pulse width (µs): nan when the output is off (full-off, the chip asleep,
        or OE high with OUTNE 00 or 1x: low or high-impedance), inf when it is full-on or OE
        high with OUTNE 01 (high: no servo pulse at all)."""
        on_l, on_h, off_l, off_h = self.registers[pca.LED0_ON_L + 4 * channel : pca.LED0_ON_L + 4 * channel + 4]
        if self.oe_high:
            return math.inf if self.registers[pca.MODE2] & 0x03 == 0x01 else math.nan
        if self.asleep or off_h & pca.FULL:
            return math.nan
        if on_h & pca.FULL:
            return math.inf
        counts = ((off_h & 0x0F) << 8 | off_l) - ((on_h & 0x0F) << 8 | on_l)
        return (counts % pca.COUNTS) * (self.registers[pca.PRE_SCALE] + 1) / self.oscillator_hz * 1e6


class EmulatedOutputEnable:
    """The GPIO line wired to the emulated PCA9685's OE pin (spotbench.deploy.output_enable):
    claimed high, as GpioOutputEnable claims it."""

    def __init__(self, chip: EmulatedPca9685) -> None:
        self.chip = chip
        chip.oe_high = True

    def enable(self) -> None:
        self.chip.oe_high = False

    def disable(self) -> None:
        self.chip.oe_high = True


class EmulatedMpu6050(Device):
    """The MPU-6050's registers; data from `source` (the simulated robot) at the chip's ranges."""

    def __init__(self, source: SimulatedRobot | None, mount: np.ndarray, who_am_i: int = 0x68) -> None:
        self.source, self.mount, self.who_am_i = source, mount, who_am_i
        self.registers = bytearray(128)
        self._power_on()

    def _power_on(self) -> None:
        self.registers[:] = bytes(128)
        self.registers[mpu.PWR_MGMT_1] = mpu.SLEEP
        self.registers[mpu.WHO_AM_I] = self.who_am_i

    def read(self, register: int, length: int) -> list[int]:
        if register == mpu.ACCEL_XOUT_H and length == mpu.BURST_LENGTH and self.source is not None:
            self._sample()
        return [self.registers[(register + i) & 0x7F] for i in range(length)]

    def write(self, register: int, data: Sequence[int]) -> None:
        for i, value in enumerate(data):
            if register + i == mpu.PWR_MGMT_1 and value & mpu.DEVICE_RESET:
                self._power_on()
            elif register + i != mpu.WHO_AM_I:
                self.registers[register + i] = int(value) & 0xFF

    def _sample(self) -> None:
        if self.registers[mpu.PWR_MGMT_1] & mpu.SLEEP or self.source is None:
            return  # asleep: the data registers keep what they hold
        gyro, accel = self.source.imu_body()
        gyro_scale = mpu.gyro_counts_per_rad_s((self.registers[mpu.GYRO_CONFIG] >> 3) & 3)
        accel_scale = mpu.accel_counts_per_m_s2((self.registers[mpu.ACCEL_CONFIG] >> 3) & 3)
        chip_gyro, chip_accel = self.mount.T @ gyro, self.mount.T @ accel
        temperature = (25.0 - 36.53) * 340.0  # 25 degC (register map 4.18)
        values = np.concatenate([chip_accel * accel_scale, [temperature], chip_gyro * gyro_scale])
        counts = np.clip(np.rint(values), -32768, 32767).astype(">i2")
        self.registers[mpu.ACCEL_XOUT_H : mpu.ACCEL_XOUT_H + mpu.BURST_LENGTH] = counts.tobytes()


class SimulatedRobot:
    """The simulated SpotMicro behind the emulated chips: servo targets from the PCA9685's
    outputs, IMU and foot-switch readings from the simulator's sensor models."""

    def __init__(self, env: SpotMicroEnv, calibration: Calibration, rng: np.random.Generator) -> None:
        self.env, self.world, self.calibration, self.rng = env, env.world, calibration, rng
        self.pca: EmulatedPca9685 | None = None
        self.steps = 0
        self.pulses_seen: list[np.ndarray] = []
        self.truth: list[tuple[float, float, float, float, bool]] = []
        """At each IMU burst: time, true roll, pitch, body x, the simulator's fall test."""
        self.poses: list[tuple[float, float, float]] = []
        """At each IMU burst: the body's world x, y (m) and heading (yaw, rad)."""
        self.tip_over: tuple[float, float] | None = None
        self.real_time = False
        """Render PyBullet's window and keep to the wall clock (--gui)."""
        self.pace = False
        """Keep to the wall clock without a window (a person drives the rehearsal)."""
        self._wall_start = time.perf_counter()
        self._reset_motion()

    def _reset_motion(self) -> None:
        state = self.world.state()
        self._state, self._rate, self._acc = state, np.zeros(3), np.zeros(3)

    @property
    def time(self) -> float:
        return self.steps * self.world.physics.dt

    def advance_to(self, t: float) -> None:
        """Step the physics to the first physics step at or after `t`, servos on the PCA9685's
        current outputs."""
        n = math.ceil((t - self.time) / self.world.physics.dt - 1e-9)
        if n <= 0:
            return
        self._apply_outputs()
        self.world.step(n)
        self.steps += n
        previous, state = self._state, self.world.state()
        interval = n * self.world.physics.dt
        self._rate = rotation_vector(previous.rotation.T @ state.rotation) / interval
        self._acc = (state.linear_velocity - previous.linear_velocity) / interval
        self._state = state
        if self.tip_over is not None and self.time >= self.tip_over[0]:
            self._tip(self.tip_over[1])
            self.tip_over = None
        if self.real_time or self.pace:
            if self.real_time:
                self.env.render()
            delay = self._wall_start + self.time - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def _apply_outputs(self) -> None:
        if self.pca is None:
            return
        us = np.array([self.pca.pulse_us(int(ch)) for ch in self.calibration.channels])
        if np.isnan(us).any():
            return  # outputs off (not started yet, or released): the servos keep their last target
        if np.isinf(us).any():
            raise RuntimeError(f"PCA9685 channels {np.flatnonzero(np.isinf(us)).tolist()} are full-on")
        self.pulses_seen.append(us)
        self.world.command(self.calibration.joint_angles(us))

    def _tip(self, angle: float) -> None:
        """Teleport the body rolled by `angle` about its forward axis, joints as they are."""
        s = self._state
        half = 0.5 * angle
        x, y, z, w = s.orientation
        rx, rw = math.sin(half), math.cos(half)  # orientation * (rotation about body x)
        rolled = np.array([w * rx + x * rw, y * rw + z * rx, z * rw - y * rx, w * rw - x * rx])
        self.world.reset_robot(s.position + np.array([0.0, 0.0, 0.05]), rolled, s.joint_angles)
        self._reset_motion()

    def imu_body(self) -> tuple[np.ndarray, np.ndarray]:
        """Body rates and specific force, as the simulated IMU reads them (noise, biases)."""
        s = self._state
        roll, pitch = roll_pitch(s.rotation)
        self.truth.append((self.time, roll, pitch, float(s.position[0]), self.fell()))
        yaw = math.atan2(float(s.rotation[1, 0]), float(s.rotation[0, 0]))
        self.poses.append((float(s.position[0]), float(s.position[1]), yaw))
        reading = self.env.imu.read(s.rotation, s.rotation @ self._rate, self._acc, self.rng)
        return reading[2:5], reading[5:8]

    def contacts(self) -> np.ndarray:
        return read_contacts(self._state.foot_contact, self.env.config.noise.contact_flip, self.rng)

    def fell(self) -> bool:
        """The simulator's own fall test on the current state (SpotMicroEnv's termination)."""
        s = self._state
        roll, pitch = roll_pitch(s.rotation)
        height = float(s.position[2]) - self.world.terrain.height_at(float(s.position[0]), float(s.position[1]))
        metrics = {"roll": roll, "pitch": pitch, "height": height}
        return has_fallen(s, metrics, self.env.config.termination)


class SimClock:
    """Simulated time for the loop: physics steps plus the bus time charged since the last sleep."""

    def __init__(self, robot: SimulatedRobot) -> None:
        self.robot = robot
        self._work = 0.0

    def charge(self, seconds: float) -> None:
        self._work += seconds

    def now(self) -> float:
        return self.robot.time + self._work

    def sleep_until(self, t: float) -> None:
        self.robot.advance_to(max(t, self.now()))
        self._work = 0.0


class SimulatedFeet:
    def __init__(self, robot: SimulatedRobot) -> None:
        self.robot = robot

    def read(self) -> np.ndarray:
        return self.robot.contacts()


@dataclass
class Rehearsal:
    result: RunResult
    distance: float
    """m along +x from the first to the last walking step."""
    fell: bool
    """The simulator's fall test failed at some walking step."""
    attitude_error: np.ndarray
    """(steps, 2) filtered minus true roll and pitch at every tick, wrapped to [-pi, pi); nan at a
    tick whose IMU read failed."""
    pca: EmulatedPca9685
    robot: SimulatedRobot
    lines: list[str] = field(default_factory=list)
    """What a dry run printed."""
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """(ticks, 3) the body's world x, y (m) and heading (rad, unwrapped) at each tick's IMU read;
    nan at a tick whose read failed."""

    def walked(self) -> tuple[float, float, float]:
        """From the first to the last walking tick: the distance forward and to the left (m) in
        the body's axes at the first, and the change of heading (rad, counter-clockwise)."""
        walk = (self.result.log.column("phase") == WALK) & ~np.isnan(self.path[:, 0])
        if not walk.any():
            return 0.0, 0.0, 0.0
        (x0, y0, yaw0), (x1, y1, yaw1) = self.path[walk][0], self.path[walk][-1]
        c, s = math.cos(yaw0), math.sin(yaw0)
        return c * (x1 - x0) + s * (y1 - y0), -s * (x1 - x0) + c * (y1 - y0), yaw1 - yaw0


@dataclass
class _Rig:
    """The simulated robot on its emulated bus, as one rehearsal uses it."""

    env: SpotMicroEnv
    robot: SimulatedRobot
    clock: SimClock
    pca: EmulatedPca9685
    bus: EmulatedBus
    contact_sensing: bool


@contextmanager
def _rig(
    controller: Controller,
    seed: int,
    seconds: float | None,
    start: str,
    terrain: str,
    randomize: bool,
    gui: bool,
    chip_mount: np.ndarray,
    who_am_i: int,
    bus_hz: float,
    tip_over: tuple[float, float] | None,
    clock_type: type[SimClock],
    faults: BusFaults | None,
) -> Iterator[_Rig]:
    """The episode `seed` of the policy's environment, the robot spawned as `start` says, behind
    an emulated PCA9685 and MPU-6050 (that one sitting as `chip_mount`); closed on the way out."""
    if start not in ("rest", "stand"):
        raise ValueError(f"start must be 'rest' or 'stand', got {start!r}")
    if gui:
        check_display()
    config = from_controller(controller).env_config(terrain, randomize, seconds)
    env = SpotMicroEnv(config=config, render_mode="human" if gui else None)
    try:
        env.reset(seed=seed)
        if start == "rest":
            ground = max(env.world.terrain.height_at(float(x), float(y)) for x, y, _ in hip_to_body(stand_feet()))
            height = ground + poses.REST_FOOT_HEIGHT + spec.FOOT_RADIUS + SPAWN_CLEARANCE
            env.world.reset_robot(np.array([0.0, 0.0, height]), np.array([0.0, 0.0, 0.0, 1.0]), poses.rest_pose())
        robot = SimulatedRobot(env, controller.calibration, np.random.default_rng([seed, 1]))
        robot.tip_over, robot.real_time = tip_over, gui
        clock = clock_type(robot)
        chip = EmulatedPca9685()
        robot.pca = chip
        imu = EmulatedMpu6050(robot, chip_mount, who_am_i)
        bus = EmulatedBus({pca.DEFAULT_ADDRESS: chip, mpu.DEFAULT_ADDRESS: imu}, clock, bus_hz, faults)
        yield _Rig(env, robot, clock, chip, bus, config.contact_sensing)
    finally:
        env.close()


def rehearse(
    controller: Controller,
    seed: int = 0,
    seconds: float | None = 10.0,
    start: str = "rest",
    terrain: str = "flat",
    randomize: bool = True,
    gui: bool = False,
    log_path: Path | None = None,
    mount: np.ndarray | None = None,
    chip_mount: np.ndarray | None = None,
    who_am_i: int = 0x68,
    bus_hz: float = DEFAULT_BUS_HZ,
    tip_over: tuple[float, float] | None = None,
    max_tilt: float | None = None,
    clock_type: type[SimClock] = SimClock,
    level: np.ndarray | None = None,
    dry_run: bool = False,
    settle: float = 0.0,
    faults: BusFaults | None = None,
    output_enable: bool = False,
    source: CommandSource | None = None,
    real_time: bool | None = None,
) -> Rehearsal:
    """One run of `robot run` on the simulated robot. `start` "rest": spawned crouched in the
    rest pose, it stands up; "stand": spawned standing as every training episode starts (the
    stand-up skipped), so that it walks the episode `deploy-check` runs on the same seed.
    `chip_mount` is how the emulated chip sits (default: as `mount` tells the loop);
    `tip_over` (time s, roll rad) tips the body over during the run; `level` is the level
    rotation the loop applies after `mount` (RunOptions.level: an imu.json's); `dry_run` runs
    `robot run --dry-run` instead, for `seconds`, its printed lines in Rehearsal.lines; `settle`
    s pass after the spawn before the command starts (the robot set down, then started);
    `faults` makes I2C transfers fail (BusFaults); `output_enable` wires a GPIO line to the
    board's OE pin (`robot run --oe-pin`); `source` gives a steering export its commands, and is
    closed when the rehearsal ends; `real_time` keeps the simulation to the wall clock (default:
    when a person drives the source, CommandSource.live; always with `gui`)."""
    mount = np.eye(3) if mount is None else mount
    try:
        return _rehearse(
            controller, seed, seconds, start, terrain, randomize, gui, log_path, mount, chip_mount, who_am_i,
            bus_hz, tip_over, max_tilt, clock_type, level, dry_run, settle, faults, output_enable, source,
            (source is not None and source.live) if real_time is None else real_time,
        )  # fmt: skip
    finally:
        if source is not None:
            source.close()


def _rehearse(
    controller: Controller,
    seed: int,
    seconds: float | None,
    start: str,
    terrain: str,
    randomize: bool,
    gui: bool,
    log_path: Path | None,
    mount: np.ndarray,
    chip_mount: np.ndarray | None,
    who_am_i: int,
    bus_hz: float,
    tip_over: tuple[float, float] | None,
    max_tilt: float | None,
    clock_type: type[SimClock],
    level: np.ndarray | None,
    dry_run: bool,
    settle: float,
    faults: BusFaults | None,
    output_enable: bool,
    source: CommandSource | None,
    real_time: bool,
) -> Rehearsal:
    with _rig(
        controller,
        seed,
        seconds,
        start,
        terrain,
        randomize,
        gui,
        mount if chip_mount is None else chip_mount,
        who_am_i,
        bus_hz,
        tip_over,
        clock_type,
        faults,
    ) as rig:
        options = RunOptions(
            max_tilt=termination_tilt(controller, max_tilt),
            seconds=seconds,
            mount=mount,
            level=level,
            stand_seconds=poses.STAND_SECONDS if start == "rest" else 0.0,
        )
        feet = SimulatedFeet(rig.robot) if rig.contact_sensing else None
        log = StepLog(log_path)
        lines: list[str] = []
        rig.robot.pace = real_time and not gui
        if settle > 0.0:
            rig.clock.sleep_until(settle)
        if dry_run:
            result = run_dry(rig.bus, controller, options, rig.clock, lines.append, feet, log, source)
        else:
            oe = EmulatedOutputEnable(rig.pca) if output_enable else None
            result = run(rig.bus, controller, options, rig.clock, feet, log, oe, source)
        outcome = _outcome(result, log, rig.pca, rig.robot)
        outcome.lines = lines
        return outcome


@dataclass
class LevelRehearsal:
    level: imu_level.Level
    path: Path
    """The imu.json written."""
    truth: np.ndarray
    """(2,) the simulator's mean roll and pitch over the calibration's readings: the body's own
    tilt, which the calibration takes for level."""
    robot: SimulatedRobot


def rehearse_level(
    controller: Controller,
    export_dir: Path,
    seed: int = 0,
    seconds: float = imu_level.LEVEL_SECONDS,
    mount: str = DEFAULT_MOUNT,
    chip_mount: np.ndarray | None = None,
    terrain: str = "flat",
    randomize: bool = True,
    tip_over: tuple[float, float] | None = None,
    settle: float = LEVEL_SETTLE_S,
) -> LevelRehearsal:
    """`robot level EXPORT_DIR --mount MOUNT` on the simulated robot: spawned in the rest pose
    (the servos holding it), left `settle` s to come to rest on the ground, then calibrated
    through the emulated MPU-6050 sitting as `chip_mount` (default: as `mount` says), noise and
    the episode's biases included. Writes `export_dir`/imu.json as the command does; a refusal
    raises as the command does and writes nothing."""
    with _rig(
        controller,
        seed,
        None,
        "rest",
        terrain,
        randomize,
        False,
        parse_mount(mount) if chip_mount is None else chip_mount,
        0x68,
        DEFAULT_BUS_HZ,
        tip_over,
        SimClock,
        None,
    ) as rig:
        rig.clock.sleep_until(settle)
        first = len(rig.robot.truth)
        level, path = imu_level.calibrate(rig.bus, rig.clock, export_dir, mount, seconds)
        truth = np.array(rig.robot.truth[first:])[:, 1:3].mean(axis=0)
        return LevelRehearsal(level, path, truth, rig.robot)


def _outcome(result: RunResult, log: StepLog, chip: EmulatedPca9685, robot: SimulatedRobot) -> Rehearsal:
    """The loop's ticks beside the simulator's truth at each tick's IMU read (the calibration's
    reads come first). A tick whose read failed (its reading held) has no truth of its own: its
    attitude error is nan, and the distance and the fall test skip it."""
    if not log.rows:
        return Rehearsal(result, 0.0, False, np.zeros((0, 2)), chip, robot)
    fresh = ~log.column("imu_held").astype(bool)
    truth = np.full((len(log.rows), 5), np.nan)
    truth[fresh] = np.array(robot.truth[CALIBRATION_SAMPLES:]).reshape(-1, 5)[: int(fresh.sum())]
    path = np.full((len(log.rows), 3), np.nan)
    path[fresh] = np.array(robot.poses[CALIBRATION_SAMPLES:]).reshape(-1, 3)[: int(fresh.sum())]
    path[fresh, 2] = np.unwrap(path[fresh, 2])
    walk = truth[(log.column("phase") == WALK) & fresh]
    distance = float(walk[-1, 3] - walk[0, 3]) if len(walk) else 0.0
    fell = bool(walk[:, 4].any())
    error = (log.column("attitude") - truth[:, 1:3] + math.pi) % (2.0 * math.pi) - math.pi
    return Rehearsal(result, distance, fell, error, chip, robot, path=path)
