"""`spotbench robot calibrate EXPORT`: measure each joint's servo into EXPORT/servos.json, one
joint at a time, by moving the servo from the keyboard (docs/robot.md, section 2).

For each joint: the PCA9685 channel it is wired to; its centre (the pulse at which the joint sits
in a pose one can check by eye or with a square: REFERENCE_POSES); its limits (one moves it
toward each end, at most LIMIT_MOVE_US at a time, and accepts the last pulse before the leg
touches anything; the limit is set LIMIT_MARGIN_US inside it); and its scale and direction (the
joint is sent up to SCALE_STEP_US from the centre, toward the side with room, and one types the
angle it turned, in degrees, signed in spotbench's joint convention). A joint whose stand or
rest pose would fall outside its limits is said, and measured again unless kept on purpose. The
file is written whole after each joint (atomically), so that stopping at any point, `q`,
Ctrl-C or the end of the input, keeps every joint finished; each servo is released (full-off)
when its joint is done, and all of them however the dialogue ends.

Nothing moves before one confirms that the leg is clear: the first pulse of a joint reaches the
servo at full speed from wherever the joint lies. While moving, a pulse is only ever one of the
servo's own range, SERVO_RANGE_US. The dialogue reads lines through `ask` and writes through
`say`, so that it runs unchanged against the emulated chip of the rehearsal
(tests/test_servo_setup.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

import numpy as np

from spotbench.deploy import poses
from spotbench.deploy.bundle import CALIBRATION_FILE
from spotbench.deploy.calibration import (
    DS3218_RANGE_US,
    DS3218_US_PER_RAD,
    JOINT_NAMES,
    Calibration,
    ServoCalibration,
)
from spotbench.deploy.pca9685 import Pca9685
from spotbench.errors import UsageError
from spotbench.fileio import write_json

SERVO_RANGE_US = DS3218_RANGE_US
"""The pulses a hobby servo takes (500-2500 µs); none outside is ever sent while calibrating."""
STEP_US, BIG_STEP_US = 5.0, 50.0
"""`+`/`-` move by STEP_US (about half a degree on a DS3218), `++`/`--` by BIG_STEP_US."""
SCALE_STEP_US = 300.0
"""How far from the centre the joint is sent to measure its scale (less where its limit is
nearer): about 27 degrees on a DS3218, a turn a protractor reads to a degree or two (a 4-7 %
error in the scale)."""
LIMIT_MARGIN_US = 40.0
"""How far inside the last safe pulse a limit is set: about 3.6 degrees on a DS3218."""
LIMIT_MOVE_US = 100.0
"""The largest move typed in while looking for a limit (about 9 degrees): slowly, toward a stop."""
MIN_ROOM_US = 100.0
"""How far from the centre each limit must be, at least: room for the scale's turn to be read."""
SCALE_SANITY = (0.5, 2.0)
"""A measured |us_per_rad| this many times the DS3218's 636.6 or more apart is refused: a
misread angle, not a servo (the 270-degree DS3218, 424 µs/rad, is inside)."""
REFERENCE_POSES = {
    "abduction": (0.0, "the leg's plane vertical"),
    "hip": (0.0, "the upper leg pointing straight down"),
    "knee": (-math.pi / 2, "a right angle between the upper and the lower leg"),
}
"""Per joint kind, the angle (rad) the centre is measured at and how to see it."""
POSITIVE = {
    "abduction": "the foot swinging toward the robot's left",
    "hip": "the foot swinging backwards",
    "knee": "the knee straightening (the foot swinging backwards)",
}
"""What a positive turn of each joint kind looks like (spotbench's convention)."""
HELP = "+ / - move 5 µs, ++ / -- move 50 µs, a number (µs) goes there, ok accepts, q stops"


class Stop(Exception):
    """`q`, or the end of the input: stop, keeping the joints already saved."""


def parse_joints(names: Sequence[str] | None) -> list[str]:
    """The joints to calibrate, in spotbench's order (all of them by default); an unknown name is
    one line listing the known ones."""
    if not names:
        return list(JOINT_NAMES)
    unknown = [name for name in names if name not in JOINT_NAMES]
    if unknown:
        raise UsageError(f"unknown joint {unknown[0]!r}: the joints are {', '.join(JOINT_NAMES)}")
    return [name for name in JOINT_NAMES if name in names]


class _Dialogue:
    def __init__(self, pca: Pca9685, ask: Callable[[str], str], say: Callable[[str], None]) -> None:
        self.pca, self.ask, self.say = pca, ask, say

    def line(self, prompt: str) -> str:
        try:
            answer = self.ask(prompt).strip()
        except EOFError:
            raise Stop from None
        if answer.lower() in ("q", "quit"):
            raise Stop
        return answer

    def number(self, prompt: str, accept: Callable[[float], str | None], default: float | None = None) -> float:
        """A number typed in; `accept` returns why a value is refused, or None."""
        while True:
            answer = self.line(prompt)
            if not answer and default is not None:
                return default
            try:
                value = float(answer)
            except ValueError:
                self.say(f"  {answer!r} is not a number")
                continue
            why = accept(value) if math.isfinite(value) else "not a finite number"
            if why is None:
                return value
            self.say(f"  {answer}: {why}")

    def send(self, channel: int, pulse: float) -> float:
        pulse = float(np.clip(pulse, *SERVO_RANGE_US))
        self.pca.write(np.array([pulse]), [channel])
        return pulse

    def jog(self, channel: int, start: float, prompt: str, max_move: float | None = None) -> float:
        """Move the servo from `start` until `ok`, a typed pulse at most `max_move` away; returns
        the pulse accepted."""
        pulse = self.send(channel, start)
        moves = {"+": STEP_US, "-": -STEP_US, "++": BIG_STEP_US, "--": -BIG_STEP_US}
        while True:
            answer = self.line(f"{prompt} {pulse:.0f} µs> ")
            if answer.lower() == "ok":
                return pulse
            if answer in moves:
                pulse = self.send(channel, pulse + moves[answer])
                continue
            try:
                wanted = float(answer)
            except ValueError:
                self.say(f"  {HELP}")
                continue
            if not SERVO_RANGE_US[0] <= wanted <= SERVO_RANGE_US[1]:
                self.say(f"  {answer}: outside the servo's {SERVO_RANGE_US[0]:.0f}-{SERVO_RANGE_US[1]:.0f} µs")
                continue
            if max_move is not None and abs(wanted - pulse) > max_move:
                self.say(f"  {answer}: more than {max_move:.0f} µs at once; near a stop, move slowly")
                continue
            pulse = self.send(channel, wanted)


def _scale_problem(degrees: float, step: float) -> str | None:
    """Why a turn of `degrees` for `step` µs is not a hobby servo's, or None."""
    if degrees == 0:
        return "the joint must have turned"
    magnitude = abs(step / math.radians(degrees)) / DS3218_US_PER_RAD
    if not SCALE_SANITY[0] <= magnitude <= SCALE_SANITY[1]:
        expected = math.degrees(abs(step) / DS3218_US_PER_RAD)
        return f"{abs(step):.0f} µs turn a hobby servo {expected:.0f} degrees or so: measure again"
    return None


def _outside(servo: ServoCalibration, index: int) -> list[str]:
    """The robot's own poses (stand, rest) that this joint's calibration cannot reach."""
    problems = []
    for pose, angles in (("stand", poses.stand_pose()), ("rest", poses.rest_pose())):
        q = float(angles[index])
        pulse = servo.centre_us + servo.us_per_rad * (q - servo.centre_rad)
        if not servo.min_us <= pulse <= servo.max_us:
            problems.append(f"the {pose} pose ({q:+.2f} rad) needs {pulse:.0f} µs")
    return problems


def _joint(d: _Dialogue, current: ServoCalibration, taken: dict[int, str], index: int) -> ServoCalibration:
    """One joint's dialogue: channel, centre, limits, scale; again until its poses fit or it is
    kept as it is."""
    name = current.name
    kind = name.split("_", 1)[1]
    centre_rad, pose = REFERENCE_POSES[kind]

    def channel_problem(value: float) -> str | None:
        if value != int(value) or not 0 <= value <= 15:
            return "a PCA9685 channel is 0-15"
        other = taken.get(int(value))
        if other in (None, name):
            return None
        free = ", ".join(str(ch) for ch in range(16) if ch not in taken)
        return f"channel {int(value)} is {other}'s (to swap two, move one through a free channel: {free})"

    d.say(f"{name} ({index + 1} of {len(JOINT_NAMES)})")
    channel = int(d.number(f"  channel [{current.channel}]: ", channel_problem, current.channel))
    guess = float(np.clip(current.centre_us + current.us_per_rad * (centre_rad - current.centre_rad), *SERVO_RANGE_US))
    while True:
        d.line(f"  the servo goes to {guess:.0f} µs at full speed from where the joint lies: clear? Enter to go ")
        d.say(f"  centre: bring the joint to {centre_rad:+.4f} rad, {pose} ({HELP})")
        centre_us = d.jog(channel, guess, f"  {name} centre")
        limits = []
        for end, sign in (("lowest", -1.0), ("highest", 1.0)):
            d.say(f"  limit: move slowly toward the {end} pulse; ok at the last one before the leg touches anything")
            while True:
                last = d.jog(channel, centre_us, f"  {name} {end}", LIMIT_MOVE_US)
                limit = last - sign * LIMIT_MARGIN_US
                if sign * (limit - centre_us) >= MIN_ROOM_US:
                    break
                room = MIN_ROOM_US + LIMIT_MARGIN_US
                d.say(f"  {last:.0f} µs is within {room:.0f} µs of the centre: the joint needs room to move")
            limits.append(limit)
        low, high = limits
        step = min(SCALE_STEP_US, max(centre_us - low, high - centre_us))
        step = step if high - centre_us >= centre_us - low else -step
        step = d.send(channel, centre_us + step) - centre_us
        d.say(f"  scale: the joint is now {step:+.0f} µs from the centre; positive is {POSITIVE[kind]}")
        ask = "  how far did it turn from the centre, in degrees (signed)? "
        degrees = d.number(ask, partial(_scale_problem, step=step))
        servo = ServoCalibration(
            name, channel, centre_us, round(centre_rad, 6), round(step / math.radians(degrees), 3), low, high
        )
        problems = _outside(servo, index)
        if not problems:
            break
        d.say(f"  {'; '.join(problems)}, outside {low:.0f}-{high:.0f} µs: the horn may sit a spline tooth off")
        if d.line("  keep it anyway (y), or measure this joint again (Enter)? ").lower() == "y":
            break
        guess = centre_us
    d.pca.off(channel)
    return servo


def calibrate_servos(
    pca: Pca9685,
    export_dir: Path,
    joints: Sequence[str],
    ask: Callable[[str], str] = input,
    say: Callable[[str], None] = print,
) -> list[str]:
    """The dialogue for `joints` against the started `pca`, each joint saved into
    EXPORT_DIR/servos.json as it is finished; returns the joints saved. The servos are released
    (full-off) however it ends."""
    path = Path(export_dir) / CALIBRATION_FILE
    calibration = Calibration.load(path)
    d = _Dialogue(pca, ask, say)
    saved: list[str] = []
    try:
        for name in joints:
            servos = list(calibration.servos)
            i = JOINT_NAMES.index(name)
            taken = {s.channel: s.name for s in servos if s.name != name}
            servos[i] = _joint(d, servos[i], taken, i)
            calibration = Calibration(servos, source=str(path))
            write_json(path, calibration.as_dict())
            saved.append(name)
            s = servos[i]
            say(
                f"  saved {name}: channel {s.channel}, {s.centre_us:.0f} µs at {s.centre_rad:+.4f} rad, "
                f"{s.us_per_rad:+.1f} µs/rad, limits {s.min_us:.0f}-{s.max_us:.0f} µs"
            )
    except (Stop, KeyboardInterrupt):
        say(f"stopped: {len(saved)} joint{'s' if len(saved) != 1 else ''} saved in {path}")
    finally:
        pca.release()
    return saved
