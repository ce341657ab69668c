"""`spotbench robot level`: the IMU's level calibration, measured once with the robot standing on a
level floor with its body level, written to EXPORT_DIR/imu.json, applied by every `robot run`.

What it corrects. At rest the accelerometer reads the specific force f (+g along body up); the
attitude filter (spotbench.deploy.attitude) takes its direction as up. An accelerometer's x/y
zero-g offset b, and a chip mounted a few degrees off the body's axes, both turn that direction
away from the body's +z: roll and pitch read a constant error of b/g (0.1 m/s^2 is 0.01 rad) plus
the mounting's tilt (3 degrees is 0.052 rad), which the policy takes for a tilted body. With the
body level, the measured up direction u = f/|f| should be +z; the level rotation L is the
smallest rotation (the shortest arc, about the horizontal axis u x z) that takes u onto +z, and
`robot run` then turns the chip's readings into the body frame with L @ mount instead of mount.

What it cannot correct. The z offset (it only scales |f|, which the direction ignores); a yaw of
the chip about the body's z axis (invisible at rest: the gyro's x and y rates stay mixed by its
sine, 5% for 3 degrees); and a body that was not level during the calibration, whose tilt becomes
the new "level". For a chip tilted on the body L is the exact inverse of that tilt at any
attitude; for an offset b it is exact with the body level and leaves at most ~phi * |b| / g at a
tilt phi (0.001 rad at the 0.1 rad a walk reaches, for 0.1 m/s^2).

imu.json holds the --mount it was measured with, L, the tilt it corrects (rad, and as roll and
pitch), the mean |f|, the number of samples, the chip's name and the date. A file that is not
JSON, lacks a key, or whose L is not a proper rotation (orthonormal, det +1, within 1e-6) is
refused with one line naming it; so is a --mount given to `robot run` that differs from the
recorded one, since L was measured through that mount.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.deploy.attitude import roll_pitch_of_up
from spotbench.deploy.bundle import LEVEL_FILE, SPEC_FILE, ExportError
from spotbench.deploy.clock import Clock
from spotbench.deploy.i2c import HardwareError, I2CBus, RetryingBus
from spotbench.deploy.imu import CALIBRATION_INTERVAL_S, BodyImu
from spotbench.deploy.mounting import DEFAULT_MOUNT, parse_mount
from spotbench.deploy.mpu6050 import DEFAULT_ADDRESS
from spotbench.errors import UsageError
from spotbench.fileio import read_json, write_json
from spotbench.robot.spec import GRAVITY

FORMAT = "spotbench-imu-level"
FORMAT_VERSION = 1
LEVEL_SECONDS = 2.0
"""Default averaging time: 200 readings, so the mean direction's noise is the accelerometer's
over sqrt(200) (the simulator's 0.05 m/s^2 gives 0.0004 rad)."""
MIN_LEVEL_SECONDS = 0.5
"""Fewer than 50 readings: the mean's noise would approach the 0.001 rad the default reaches."""
MAX_LEVEL_TILT = 0.15
"""rad: the most a level calibration corrects. A typical x/y zero-g offset (the simulator draws
0.1 m/s^2 RMS per axis, spotbench.sim.sensors: 0.01 rad; the datasheet's worst case is several
times that) plus a board glued 3-4 degrees off (0.05-0.07 rad) stay below it; a wrong --mount (90
degrees or more) is far above it."""
MAX_REST_ACCEL_SPREAD = 0.2
"""m/s^2: an accelerometer axis spreading (standard deviation) more than this was not at rest.
A still MPU-6050 at its ~20 Hz low-pass spreads ~0.02 m/s^2, the simulator 0.05; a mean
horizontal acceleration of 0.1 m/s^2 would tilt the measured up by 0.01 rad."""
GRAVITY_TOLERANCE = 0.2
"""The mean |f| at rest must be within this fraction of g: the datasheet's sensitivity tolerance
is 3%, so anything further is a chip at the wrong range or not at rest."""
ROTATION_TOLERANCE = 1e-6
KEYS = ("format", "mount", "level_rotation", "tilt", "roll", "pitch", "accel_norm", "samples", "chip", "date")


@dataclass(frozen=True)
class Level:
    """One level calibration, as imu.json records it."""

    mount: str
    """The --mount text the readings were turned into the body frame with."""
    rotation: np.ndarray
    """(3, 3) L: body frame through `mount` -> level body frame."""
    tilt: float
    """rad: the angle between the measured up and +z, which is L's angle."""
    roll: float
    pitch: float
    """rad: the roll and pitch the IMU read at rest before L."""
    accel_norm: float
    """m/s^2: the mean specific force's length."""
    samples: int
    chip: str
    date: str

    def summary(self, path: Path) -> str:
        """`robot level`'s one line: what it measured and what it wrote."""
        return (
            f"{self.chip} through --mount {self.mount}: at rest |f| {self.accel_norm:.3f} m/s^2 over {self.samples} "
            f"readings, tilted {self.tilt:.4f} rad (roll {self.roll:+.4f}, pitch {self.pitch:+.4f}); wrote {path}, "
            "which robot run corrects its readings by from now on"
        )

    def chip_to_body(self) -> np.ndarray:
        """The rotation `robot run` turns the chip's readings with: L @ mount."""
        return self.rotation @ parse_mount(self.mount)

    def as_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "mount": self.mount,
            "level_rotation": self.rotation.tolist(),
            "tilt": self.tilt,
            "roll": self.roll,
            "pitch": self.pitch,
            "accel_norm": self.accel_norm,
            "samples": self.samples,
            "chip": self.chip,
            "date": self.date,
        }


def level_rotation(up: np.ndarray) -> np.ndarray:
    """The shortest-arc rotation taking the direction `up` onto +z: about the axis up x z by the
    angle between them (Rodrigues' formula in the form I + [v]x + [v]x^2 / (1 + c), v = u x z,
    c = u . z), the identity for an up already along +z. Undefined for up along -z."""
    u = np.asarray(up, dtype=float) / float(np.linalg.norm(up))
    c = float(u[2])
    if c <= -1.0 + 1e-9:
        raise ValueError("up points along -z: no unique shortest rotation onto +z")
    v = np.array([u[1], -u[0], 0.0])  # u x (0, 0, 1)
    skew = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + skew + skew @ skew / (1.0 + c)


def rotation_angle(rotation: np.ndarray) -> float:
    """rad: how far a rotation matrix turns (for L, the tilt it corrects)."""
    return math.acos(min(max((float(np.trace(rotation)) - 1.0) / 2.0, -1.0), 1.0))


def is_rotation(matrix: np.ndarray, tolerance: float = ROTATION_TOLERANCE) -> bool:
    """A proper rotation: 3 x 3, finite, orthonormal and of determinant +1, within `tolerance`."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        return False
    return bool(np.abs(m.T @ m - np.eye(3)).max() <= tolerance and abs(np.linalg.det(m) - 1.0) <= tolerance)


def from_mean_force(force: np.ndarray, mount: str, samples: int, chip: str) -> Level:
    """The level calibration for a mean body-frame specific force at rest; a tilt over
    MAX_LEVEL_TILT or a length far from g is refused (HardwareError), since L would then correct
    a slope, a wrong --mount or a broken chip rather than a small misalignment."""
    norm = float(np.linalg.norm(force))
    if abs(norm - GRAVITY) > GRAVITY_TOLERANCE * GRAVITY:
        raise HardwareError(
            f"at rest the accelerometer reads |f| = {norm:.2f} m/s^2, not ~{GRAVITY}: the chip is not at rest or "
            "not reading gravity; nothing written"
        )
    up = np.asarray(force, dtype=float) / norm
    tilt = math.acos(min(max(float(up[2]), -1.0), 1.0))
    roll, pitch = roll_pitch_of_up(up)
    if tilt > MAX_LEVEL_TILT:
        raise HardwareError(
            f"at rest the IMU reads a tilt of {tilt:.3f} rad (roll {roll:+.3f}, pitch {pitch:+.3f}), more than the "
            f"{MAX_LEVEL_TILT} rad a level calibration corrects: that is not a level robot, or --mount {mount} is "
            "wrong; nothing written"
        )
    date = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    return Level(mount, level_rotation(up), tilt, roll, pitch, norm, samples, chip, date)


def check_seconds(seconds: float) -> float:
    """--seconds, refused under MIN_LEVEL_SECONDS: fewer readings average too little noise away."""
    if not seconds >= MIN_LEVEL_SECONDS:
        raise UsageError(f"--seconds {seconds:g}: a level calibration averages at least {MIN_LEVEL_SECONDS} s")
    return seconds


def measure(
    bus: I2CBus,
    clock: Clock,
    mount: str = DEFAULT_MOUNT,
    seconds: float = LEVEL_SECONDS,
    address: int = DEFAULT_ADDRESS,
    bus_number: int | None = None,
) -> Level:
    """Start the IMU as `robot run` does, check that the robot rests (the gyro's spread, as the
    gyro calibration checks it, and the accelerometer's), average the body-frame specific force
    over `seconds`, and compute L. Drives nothing but the IMU; its failed reads are tried again
    at once and then ridden out, as in `robot run` (spotbench.deploy.i2c)."""
    check_seconds(seconds)
    imu = BodyImu.start(RetryingBus(bus), parse_mount(mount), clock, CALIBRATION_INTERVAL_S, address, bus_number)
    samples = int(round(seconds / CALIBRATION_INTERVAL_S))
    advice = "set it on a level floor and keep it still; nothing written"
    _, accels = imu.at_rest(clock, samples, "the level calibration", advice)
    spread = float(np.std(accels, axis=0).max())
    if spread > MAX_REST_ACCEL_SPREAD:
        raise HardwareError(
            f"the robot moved during the level calibration (specific force spread {spread:.3f} m/s^2, more than "
            f"{MAX_REST_ACCEL_SPREAD}): {advice}"
        )
    return from_mean_force(np.mean(accels, axis=0), mount, samples, imu.chip.chip)


def check_export_dir(export_dir: Path) -> Path:
    """imu.json's path in an export directory (one holding controller.json)."""
    export_dir = Path(export_dir)
    if not (export_dir / SPEC_FILE).is_file():
        raise ExportError(f"{export_dir} is not an export directory (no {SPEC_FILE}; made by `spotbench export`)")
    return export_dir / LEVEL_FILE


def calibrate(
    bus: I2CBus,
    clock: Clock,
    export_dir: Path,
    mount: str = DEFAULT_MOUNT,
    seconds: float = LEVEL_SECONDS,
    address: int = DEFAULT_ADDRESS,
    bus_number: int | None = None,
) -> tuple[Level, Path]:
    """`robot level`: measure through `mount` alone (an existing imu.json plays no part), then
    replace imu.json atomically; a refusal writes nothing, so an existing imu.json stays as it
    was. Returns the calibration and the file written."""
    path = check_export_dir(export_dir)
    level = measure(bus, clock, mount, seconds, address, bus_number)
    write_json(path, level.as_json())
    return level, path


def _number(data: dict[str, Any], key: str, path: Path) -> float:
    value = data[key]
    try:
        number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    except OverflowError:  # an integer too large for a float
        number = math.nan
    if not math.isfinite(number):
        raise ExportError(f"{path}: {key!r} is {value!r}, expected a number; re-run spotbench robot level")
    return number


def read_level(export_dir: Path) -> Level | None:
    """The export's imu.json, checked (module docstring), or None when there is none."""
    path = Path(export_dir) / LEVEL_FILE
    if not path.exists():
        return None
    what = "an IMU level calibration written by spotbench robot level"
    try:
        data = read_json(path, KEYS, what)
    except UsageError as exc:  # not JSON, not an object, a key missing: the message names the file
        raise ExportError(str(exc)) from None
    redo = "re-run spotbench robot level"
    if data["format"] != FORMAT or data.get("format_version") != FORMAT_VERSION:
        raise ExportError(
            f"{path} is not {what} (format {FORMAT!r} version {FORMAT_VERSION} expected, found "
            f"{data['format']!r} version {data.get('format_version')!r}); {redo}"
        )
    try:
        rotation = np.array(data["level_rotation"], dtype=float)
    except (TypeError, ValueError):
        rotation = np.full(1, np.nan)
    if not is_rotation(rotation):
        raise ExportError(
            f"{path}: level_rotation is not a proper rotation (3 x 3, orthonormal, det +1, within "
            f"{ROTATION_TOLERANCE}); {redo}"
        )
    if rotation_angle(rotation) > MAX_LEVEL_TILT + ROTATION_TOLERANCE:
        raise ExportError(
            f"{path}: level_rotation turns {rotation_angle(rotation):.3f} rad, more than the {MAX_LEVEL_TILT} rad "
            f"robot level corrects; {redo}"
        )
    mount = data["mount"]
    if not isinstance(mount, str) or not isinstance(data["chip"], str) or not isinstance(data["date"], str):
        raise ExportError(f"{path}: mount, chip and date must be strings; {redo}")
    try:
        parse_mount(mount)
    except UsageError as exc:
        raise ExportError(f"{path}: {exc}; {redo}") from None
    samples = data["samples"]
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ExportError(f"{path}: samples is {samples!r}, expected a positive count; {redo}")
    tilt, roll, pitch, norm = (_number(data, key, path) for key in ("tilt", "roll", "pitch", "accel_norm"))
    return Level(mount, rotation, tilt, roll, pitch, norm, samples, data["chip"], data["date"])


def resolve_mount(export_dir: Path, given: str | None) -> tuple[np.ndarray, Level | None]:
    """`robot run`'s chip -> body mount and the level calibration to apply on top of it: imu.json's
    mount and L when the export has one, else --mount (default x,y,z). A --mount that differs
    from the recorded one is refused: L was measured through the recorded mount."""
    mount = parse_mount(given) if given is not None else None
    level = read_level(export_dir)
    if level is None:
        return (mount if mount is not None else parse_mount(DEFAULT_MOUNT)), None
    if mount is not None and not np.array_equal(mount, parse_mount(level.mount)):
        raise UsageError(
            f"--mount {given} differs from --mount {level.mount}, which {Path(export_dir) / LEVEL_FILE} was measured "
            f"with: re-run spotbench robot level --mount {given}, or leave --mount out"
        )
    return parse_mount(level.mount), level
