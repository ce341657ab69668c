"""Servo calibration: joint angle (rad, spotbench's joint convention) -> pulse width (µs).

Per joint, a JSON entry a user edits for their robot (docs/robot.md says how to measure it):
    name        FL_abduction, FL_hip, FL_knee, FR_..., BL_..., BR_... (spotbench's joint order)
    channel     the PWM output (PCA9685 channel 0-15) the servo is wired to
    centre_us   the pulse width at which the joint sits at centre_rad
    centre_rad  the joint angle of that pose
    us_per_rad  microseconds per radian of joint angle, signed: a servo mounted mirrored turns the
                joint the other way for a longer pulse, so its value is negative
    min_us, max_us  the pulses never to leave (the servo's travel and the leg's mechanical stops)
    pulse = clip(centre_us + us_per_rad * (q - centre_rad), min_us, max_us)

The default is for DS3218 servos, 180° version: 500-2500 µs over 180°, i.e. 2000/π = 636.6 µs/rad
around a 1500 µs centre (the 270° version is 2000 µs / 270° = 424.4 µs/rad). It centres each joint
at the middle of its range in spotbench.robot.spec, limits the pulses to the joint limits, and
assumes the right legs' servos are mounted mirrored to the left legs' (negative us_per_rad). It is
a starting point: every real robot needs its own centres and signs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.deploy.bundle import ExportError, read_json
from spotbench.robot import spec

JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{kind}" for leg in spec.LEG_NAMES for kind in spec.JOINT_KINDS)
DS3218_CENTRE_US = 1500.0
DS3218_US_PER_RAD = 2000.0 / math.pi
DS3218_RANGE_US = (500.0, 2500.0)


@dataclass(frozen=True)
class ServoCalibration:
    """One joint's servo (see the module docstring for each field)."""

    name: str
    channel: int
    centre_us: float
    centre_rad: float
    us_per_rad: float
    min_us: float
    max_us: float

    def check(self) -> None:
        numbers = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("name", "channel")}
        for key, value in numbers.items():
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ExportError(f"servo {self.name}: {key} must be a finite number, got {value!r}")
        if type(self.channel) is not int or not 0 <= self.channel <= 15:
            raise ExportError(f"servo {self.name}: channel must be an integer 0-15, got {self.channel!r}")
        if self.us_per_rad == 0:
            raise ExportError(f"servo {self.name}: us_per_rad must not be 0")
        if not 0 < self.min_us < self.max_us:
            raise ExportError(f"servo {self.name}: need 0 < min_us < max_us, got {self.min_us} and {self.max_us}")


class Calibration:
    """The 12 servos, in spotbench's joint order."""

    def __init__(self, servos: list[ServoCalibration], source: str = "") -> None:
        names = tuple(s.name for s in servos)
        if names != JOINT_NAMES:
            raise ExportError(
                f"{source or 'calibration'}: expected the joints {', '.join(JOINT_NAMES)} in that order, "
                f"got {', '.join(names)}"
            )
        for servo in servos:
            servo.check()
        channels = [s.channel for s in servos]
        if len(set(channels)) != len(channels):
            raise ExportError(f"{source or 'calibration'}: two joints share a channel: {channels}")
        self.servos = servos
        self.channels = np.array(channels)
        self._centre_us = np.array([s.centre_us for s in servos])
        self._centre_rad = np.array([s.centre_rad for s in servos])
        self._us_per_rad = np.array([s.us_per_rad for s in servos])
        self.min_us = np.array([s.min_us for s in servos])
        self.max_us = np.array([s.max_us for s in servos])

    def pulse_widths(self, q: np.ndarray) -> np.ndarray:
        """(12,) pulse widths in µs for joint angles q (rad), always inside [min_us, max_us]; a
        non-finite angle raises ValueError (a robot must never be sent a NaN)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (len(JOINT_NAMES),):
            raise ValueError(f"expected {len(JOINT_NAMES)} joint angles, got shape {q.shape}")
        if not np.isfinite(q).all():
            bad = int(np.flatnonzero(~np.isfinite(q))[0])
            raise ValueError(f"joint angle {JOINT_NAMES[bad]} is {q[bad]}: angles must be finite")
        return np.clip(self._centre_us + self._us_per_rad * (q - self._centre_rad), self.min_us, self.max_us)

    def joint_angles(self, pulse_us: np.ndarray) -> np.ndarray:
        """(12,) the inverse of `pulse_widths` inside the limits: the joint angles (rad) that
        pulses (µs, in joint order) command; what the emulated servo board in the rehearsal
        hands the simulated servos."""
        return self._centre_rad + (np.asarray(pulse_us, dtype=float) - self._centre_us) / self._us_per_rad

    def as_dict(self) -> dict[str, Any]:
        return {"servos": [asdict(s) for s in self.servos]}

    @classmethod
    def load(cls, path: Path) -> Calibration:
        data = read_json(path)
        known = {f.name for f in fields(ServoCalibration)}
        try:
            entries = data["servos"]
            servos = []
            for entry in entries:
                missing, unknown = known - set(entry), set(entry) - known
                if missing or unknown:
                    raise ExportError(
                        f"{path}: servo {entry.get('name', '?')} lacks {sorted(missing)} "
                        f"/ has unknown {sorted(unknown)}"
                    )
                servos.append(ServoCalibration(**entry))
        except (KeyError, TypeError, AttributeError):
            raise ExportError(f'{path}: expected {{"servos": [12 objects with {", ".join(sorted(known))}]}}') from None
        return cls(servos, source=str(path))

    @classmethod
    def ds3218(cls) -> Calibration:
        """The documented default (module docstring)."""
        servos = []
        for i, name in enumerate(JOINT_NAMES):
            lower, upper = float(spec.JOINT_LIMITS_LOWER[i]), float(spec.JOINT_LIMITS_UPPER[i])
            centre = 0.5 * (lower + upper)
            gain = round(DS3218_US_PER_RAD * spec.leg_side(i // spec.JOINTS_PER_LEG), 3)
            ends = sorted(DS3218_CENTRE_US + gain * (q - centre) for q in (lower, upper))
            lo, hi = max(ends[0], DS3218_RANGE_US[0]), min(ends[1], DS3218_RANGE_US[1])
            servos.append(
                ServoCalibration(name, i, DS3218_CENTRE_US, round(centre, 6), gain, round(lo, 1), round(hi, 1))
            )
        return cls(servos, source="DS3218 default")
