"""The operator on the robot (issue 42): where a steering export's velocity command comes from,
behind one small interface, so that `robot run` and its rehearsal (`robot sim`) take the same
sources, and the limits every command passes through on its way to the policy.

    source.poll(t) -> Command   the command asked now; t is the loop's time in seconds since the
                                walk started (negative during the stand-up)
    source.stopped              "" while the operator is there; else, in one line, why the run
                                must end: the operator gone (device unplugged, out of range, the
                                terminal closed) or a stop button or quit key pressed
    source.name                 how the log and the messages name it
    source.live                 a person drives it (the rehearsal then runs in real time)
    source.close()              give the device back (the terminal's mode restored); idempotent

`poll` never raises: a read that fails is the operator gone, said in `stopped`. The sources:

- FixedCommand: one command (`--command VX,VY,WZ`), held.
- TimedCommands: a timed sequence (`--commands "VX,VY,WZ@T ..."`, as `spotbench walk` takes it),
  its times counted from the start of the walk; each entry holds until the next.
- Gamepad: the Linux joystick interface (linux/joystick.h), read directly: 8-byte events, struct
  js_event { u32 time (ms); s16 value; u8 type (JS_EVENT_BUTTON 0x01, JS_EVENT_AXIS 0x02, or'ed
  with JS_EVENT_INIT 0x80 for the state sent when the device is opened); u8 number; }. A
  character device must answer the joystick ioctls JSIOCGAXES, JSIOCGBUTTONS and JSIOCGNAME (else
  it is "not a joystick"); a FIFO or a pty carrying the same events is taken as it is (that is how
  the rehearsal and the tests feed it). Three axes (`--axes`, AxisMap) give vx, vy and wz: DEAD_ZONE
  of the stick's travel around the centre is zero, the rest scales to the trained range (a full
  deflection is the range's end, which differs forwards and backwards). A stick held off centre
  when the pad is opened is ignored until every mapped stick has been seen back in its dead zone.
  One button (`--stop-button`) ends the run.
- Keyboard: a terminal, in raw mode (no echo, no line buffering, Ctrl-Z and Ctrl-\\ disabled;
  Ctrl-C stays SIGINT, which `robot run` turns into a stop), entered at the first poll and left
  at close, so only while the run's signal handlers are installed. Keys step the command
  (KEY_STEPS); a component that no key has refreshed for KEY_HOLD_S decays to zero at KEY_DECAY,
  so a key held, repeated or stuck, or a link that freezes without closing, cannot run away.

Limits (CommandLimiter, shared by every source, applied by spotbench.deploy.runtime each tick):
each command is clipped to the export's trained ranges (controller.json's "command" segment: the
policy never saw a command outside them), then slew-rate limited at the export's own gait's
rates (GaitConfig.command_accel and command_yaw_accel, 0.4 m/s^2 and 2.5 rad/s^2 by default: the
steered gait follows a command at those rates anyway, so the command the policy reads never runs
ahead of what the feet do). A stop ramps the command to zero at the same rates.

Pure Python (os, termios, fcntl, select, struct): nothing here needs more than the `[robot]` install.
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import select
import stat
import struct
import termios
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from spotbench.errors import UsageError
from spotbench.gait.command import COMMAND_NAMES, COMMAND_UNITS, Command, command_at

if TYPE_CHECKING:
    from spotbench.deploy.controller import Controller

Ranges = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
"""(low, high) of vx (m/s), vy (m/s) and wz (rad/s)."""


class CommandSource:
    """Where the command comes from (module docstring). Subclasses set `name` and override `poll`."""

    name = "command source"
    live = False

    def __init__(self) -> None:
        self.stopped = ""

    def poll(self, t: float) -> Command:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> CommandSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _in_ranges(command: Command, ranges: Ranges, what: str) -> Command:
    """`command` unchanged, or a UsageError naming the component outside the trained range."""
    for name, unit, value, (low, high) in zip(COMMAND_NAMES, COMMAND_UNITS, command, ranges):
        if not low <= value <= high:
            raise UsageError(
                f"{what}: {name} {value:g} {unit} is outside the range the policy was trained on, "
                f"[{low:g}, {high:g}] {unit}"
            )
    return command


class FixedCommand(CommandSource):
    """One command, held for the whole walk."""

    def __init__(self, command: Command, ranges: Ranges | None = None) -> None:
        super().__init__()
        self.command = command if ranges is None else _in_ranges(command, ranges, f"--command {command}")
        self.name = f"fixed command {self.command}"

    def poll(self, t: float) -> Command:
        return self.command


class TimedCommands(CommandSource):
    """A timed sequence [(start s, Command)], the first at 0 s of the walk (spotbench.gait.command)."""

    def __init__(self, sequence: Sequence[tuple[float, Command]], ranges: Ranges | None = None) -> None:
        super().__init__()
        if not sequence:
            raise UsageError("--commands: an empty sequence")
        if ranges is not None:
            for start, command in sequence:
                _in_ranges(command, ranges, f"--commands entry {command}@{start:g}")
        self.sequence = list(sequence)
        self.name = "timed commands " + " ".join(f"{c}@{s:g}" for s, c in self.sequence)

    def poll(self, t: float) -> Command:
        return command_at(self.sequence, max(t, 0.0))


# --- the limits ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CommandLimits:
    ranges: Ranges
    """The trained ranges: (low, high) of vx, vy (m/s) and wz (rad/s)."""
    accel: tuple[float, float, float]
    """Slew-rate limits: m/s^2 for vx and vy, rad/s^2 for wz."""

    @classmethod
    def of(cls, controller: Controller) -> CommandLimits:
        """A steering export's limits: its trained ranges and its gait's slew rates."""
        ranges = controller.command_ranges
        if ranges is None:
            raise ValueError("this export was trained without commands: its policy takes none")
        gait = controller.gait.config
        low_high = tuple((float(lo), float(hi)) for lo, hi in ranges)
        return cls(low_high, (gait.command_accel, gait.command_accel, gait.command_yaw_accel))  # type: ignore[arg-type]

    def describe(self) -> str:
        parts = [f"{n} [{lo:g}, {hi:g}] {u}" for n, u, (lo, hi) in zip(COMMAND_NAMES, COMMAND_UNITS, self.ranges)]
        return f"{', '.join(parts)}; slew {self.accel[0]:g} m/s^2, {self.accel[2]:g} rad/s^2"


class CommandLimiter:
    """Every source's command on its way to the policy: clipped to the trained ranges (counted in
    `clipped`), then moved from the last command by at most `accel` x dt per component."""

    def __init__(self, limits: CommandLimits, dt: float) -> None:
        self.limits, self.dt = limits, dt
        self.current = Command()
        self.clipped = 0

    def reset(self) -> None:
        self.current = Command()

    def step(self, asked: Command) -> Command:
        inside = Command(*(min(max(v, lo), hi) for v, (lo, hi) in zip(asked, self.limits.ranges)))
        self.clipped += inside != asked
        self.current = Command(
            *(
                now + min(max(goal - now, -a * self.dt), a * self.dt)
                for now, goal, a in zip(self.current, inside, self.limits.accel)
            )
        )
        return self.current


# --- the Linux joystick interface ------------------------------------------------------------------
JS_EVENT = struct.Struct("=IhBB")
"""struct js_event: u32 time (ms), s16 value, u8 type, u8 number; native byte order (the Pi's)."""
JS_EVENT_BUTTON, JS_EVENT_AXIS, JS_EVENT_INIT = 0x01, 0x02, 0x80


def _ior(number: int, size: int) -> int:
    """_IOR('j', number, size): the joystick ioctls' request numbers (asm-generic/ioctl.h)."""
    return (2 << 30) | (size << 16) | (ord("j") << 8) | number


JSIOCGAXES = _ior(0x11, 1)
JSIOCGBUTTONS = _ior(0x12, 1)
NAME_LENGTH = 128
JSIOCGNAME = _ior(0x13, NAME_LENGTH)
AXIS_FULL = 32767
DEAD_ZONE = 0.15
"""Of a stick's travel around its centre, read as zero: a worn stick rests several percent off
centre (XInput's own recommended dead zone is 24 % for the left stick), and a robot that creeps
while nobody touches the pad is worse than a little lost travel. The rest of the travel is
rescaled, so the command starts from zero at the dead zone's edge."""
DEFAULT_AXES = "-1,-0,-3"
"""vx from axis 1 inverted (left stick up), vy from axis 0 inverted (left stick left), wz from
axis 3 inverted (right stick left: counter-clockwise): the axis order of the kernel's xpad
driver (Xbox pads, 8BitDo in X-input mode) and of hid-playstation (DualShock 4, DualSense), where
up and left read negative. Checked against no real pad (docs/robot.md)."""
DEFAULT_STOP_BUTTON = 1
"""B on an Xbox pad (xpad), Circle on a DualShock 4 or DualSense (hid-playstation)."""
GAMEPAD_WAIT_S = 2.0
"""How long opening a gamepad waits for its first events: a joystick device sends its whole state
at once when opened; a FIFO or pty must have its writer sending by then."""
READS_PER_POLL = 64
"""At most this many reads per poll (a writer flooding a FIFO cannot hold up the loop)."""


@dataclass(frozen=True)
class AxisMap:
    """Which joystick axis gives vx, vy and wz, and whether it is inverted."""

    axes: tuple[int, int, int]
    inverted: tuple[bool, bool, bool]

    def __str__(self) -> str:
        return ",".join(("-" if inv else "") + str(a) for a, inv in zip(self.axes, self.inverted))


def parse_axes(text: str) -> AxisMap:
    """'VX,VY,WZ' axis numbers, each '-' prefixed to invert it (e.g. '-1,-0,-3'); UsageError else."""
    parts = [p.strip() for p in text.split(",")]
    axes, inverted = [], []
    for part in parts:
        digits = part[1:] if part.startswith("-") else part
        if not (digits.isascii() and digits.isdigit()) or int(digits) > 255:
            raise UsageError(f"--axes {text!r} is not VX,VY,WZ joystick axis numbers, '-' to invert (e.g. -1,-0,-3)")
        axes.append(int(digits))
        inverted.append(part.startswith("-"))
    if len(axes) != 3:
        raise UsageError(f"--axes {text!r} is not VX,VY,WZ joystick axis numbers, '-' to invert (e.g. -1,-0,-3)")
    if len(set(axes)) != 3:
        raise UsageError(f"--axes {text!r} maps one axis to two commands")
    return AxisMap((axes[0], axes[1], axes[2]), (inverted[0], inverted[1], inverted[2]))


def stick(value: int, dead_zone: float = DEAD_ZONE) -> float:
    """A joystick axis value (-32767..32767) in [-1, 1], its dead zone zero and the rest rescaled."""
    n = min(max(value / AXIS_FULL, -1.0), 1.0)
    if abs(n) <= dead_zone:
        return 0.0
    return math.copysign((abs(n) - dead_zone) / (1.0 - dead_zone), n)


def _gone(what: str, exc: OSError | None) -> str:
    if exc is None:
        return f"{what} closed (end of file)"
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENODEV:
        reason += ": unplugged, or out of range"
    return f"{what} is gone ({reason})"


def _raw(fd: int, keep_signals: bool) -> list | None:
    """Put the terminal on `fd` into raw mode; returns its attributes before (None: not a tty).
    keep_signals: Ctrl-C stays SIGINT (Ctrl-Z and Ctrl-\\ are disabled all the same)."""
    if not os.isatty(fd):
        return None
    before = termios.tcgetattr(fd)
    attrs = termios.tcgetattr(fd)
    attrs[0] &= ~(
        termios.IXON | termios.ICRNL | termios.INLCR | termios.IGNCR | termios.ISTRIP | termios.BRKINT | termios.PARMRK
    )
    attrs[3] &= ~(termios.ECHO | termios.ICANON | termios.IEXTEN | termios.ECHONL)
    if keep_signals:
        attrs[6][termios.VSUSP] = attrs[6][termios.VQUIT] = b"\0"  # _POSIX_VDISABLE on Linux
    else:
        attrs[3] &= ~termios.ISIG
        attrs[1] &= ~termios.OPOST
        attrs[2] = (attrs[2] & ~(termios.CSIZE | termios.PARENB)) | termios.CS8
    attrs[6][termios.VMIN], attrs[6][termios.VTIME] = 1, 0
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    return before


def _restore(fd: int, before: list | None) -> None:
    if before is None:
        return
    try:
        termios.tcsetattr(fd, termios.TCSADRAIN, before)
    except (termios.error, OSError):  # the terminal is gone: nothing left to restore
        pass


class Gamepad(CommandSource):
    """A Linux joystick device (or a FIFO or pty carrying its events): module docstring."""

    live = True

    def __init__(
        self, fd: int, path: str, kind: str, ranges: Ranges, axes: AxisMap, stop_button: int, tty: list | None
    ) -> None:
        super().__init__()
        self.fd, self.path, self.kind, self.ranges, self.axes = fd, path, kind, ranges, axes
        self.stop_button = stop_button
        self._tty = tty
        self._buffer = b""
        self.values = [0, 0, 0]
        """The mapped axes' last raw values (vx, vy, wz order)."""
        self.armed = True
        """Off while a stick held off centre at the start has not been let go."""
        self.events = 0
        self.name = f"gamepad {path} ({kind}; axes {axes}, stop button {stop_button})"

    @classmethod
    def open(
        cls,
        path: str,
        ranges: Ranges,
        axes: AxisMap | None = None,
        stop_button: int = DEFAULT_STOP_BUTTON,
        wait_s: float = GAMEPAD_WAIT_S,
    ) -> Gamepad:
        """Open and identify `path`, and read the state it sends first (up to `wait_s`); a
        UsageError in one line for a path that is missing, not a joystick, lacks a mapped axis or
        the stop button, or sends nothing."""
        axes = axes or parse_axes(DEFAULT_AXES)
        what = f"--gamepad {path}"
        try:
            mode = os.stat(path).st_mode
        except FileNotFoundError:
            raise UsageError(f"{what}: no such device (is the pad connected? ls /dev/input/js*)") from None
        except OSError as exc:
            raise UsageError(f"{what}: {exc.strerror}") from None
        if not (stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)):
            raise UsageError(f"{what} is not a joystick (not a device, FIFO or pty; joysticks are /dev/input/jsN)")
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
        except PermissionError:
            raise UsageError(
                f"{what}: permission denied (add yourself to the group that owns it, usually input: "
                "sudo usermod -aG input $USER, then log in again)"
            ) from None
        except OSError as exc:
            raise UsageError(f"{what}: {exc.strerror}") from None
        try:
            if stat.S_ISFIFO(mode):
                kind, tty = "FIFO", None
            elif os.isatty(fd):
                kind, tty = "pty", _raw(fd, keep_signals=False)
            else:
                kind, tty = cls._identify(fd, what, axes, stop_button), None
            pad = cls(fd, path, kind, ranges, axes, stop_button, tty)
        except BaseException:
            os.close(fd)
            raise
        try:
            ready, _, _ = select.select([fd], [], [], wait_s)
            if not ready:
                raise UsageError(
                    f"{what} sent nothing within {wait_s:g} s (a joystick sends its state when opened; "
                    "a FIFO or pty needs its writer)"
                )
            pad._read()
            if pad.stopped and not pad.events:
                raise UsageError(f"{what}: {pad.stopped} before sending anything")
        except BaseException:
            pad.close()
            raise
        return pad

    @staticmethod
    def _identify(fd: int, what: str, axes: AxisMap, stop_button: int) -> str:
        """The joystick's name, its axes and buttons checked against the mapping."""
        try:
            n_axes = fcntl.ioctl(fd, JSIOCGAXES, bytes(1))[0]
            n_buttons = fcntl.ioctl(fd, JSIOCGBUTTONS, bytes(1))[0]
            name = fcntl.ioctl(fd, JSIOCGNAME, bytes(NAME_LENGTH)).split(b"\0", 1)[0].decode(errors="replace")
        except OSError as exc:
            raise UsageError(
                f"{what} is not a joystick (JSIOCGAXES: {exc.strerror}; joysticks are /dev/input/jsN)"
            ) from None
        if max(axes.axes) >= n_axes:
            raise UsageError(
                f"--axes {axes} needs axis {max(axes.axes)}, but {name!r} has {n_axes} axes (0-{n_axes - 1})"
            )
        if stop_button >= n_buttons:
            raise UsageError(f"--stop-button {stop_button}: {name!r} has {n_buttons} buttons (0-{n_buttons - 1})")
        return f"{name!r}, {n_axes} axes, {n_buttons} buttons"

    def _read(self) -> None:
        for _ in range(READS_PER_POLL):
            try:
                data = os.read(self.fd, 64 * JS_EVENT.size)
            except BlockingIOError:
                return
            except OSError as exc:
                self.stopped = self.stopped or _gone(f"the gamepad {self.path}", exc)
                return
            if not data:
                self.stopped = self.stopped or _gone(f"the gamepad {self.path}", None)
                return
            self._buffer += data
            whole = len(self._buffer) - len(self._buffer) % JS_EVENT.size
            for offset in range(0, whole, JS_EVENT.size):
                self._event(*JS_EVENT.unpack_from(self._buffer, offset))
            self._buffer = self._buffer[whole:]

    def _event(self, time_ms: int, value: int, kind: int, number: int) -> None:
        self.events += 1
        initial = bool(kind & JS_EVENT_INIT)
        kind &= ~JS_EVENT_INIT
        if kind == JS_EVENT_BUTTON and number == self.stop_button and value:
            self.stopped = self.stopped or f"stop button {number} pressed on the gamepad {self.path}"
        elif kind == JS_EVENT_AXIS and number in self.axes.axes:
            self.values[self.axes.axes.index(number)] = value
            if initial and stick(value) != 0.0:
                self.armed = False
            elif not self.armed and all(stick(v) == 0.0 for v in self.values):
                self.armed = True

    def command(self) -> Command:
        """The command the sticks ask for now (zero until armed)."""
        if not self.armed:
            return Command()
        out = []
        for value, inverted, (low, high) in zip(self.values, self.axes.inverted, self.ranges):
            n = -stick(value) if inverted else stick(value)
            out.append(n * high if n > 0 else -n * low)
        return Command(*out)

    def poll(self, t: float) -> Command:
        if not self.stopped:
            self._read()
        return self.command()

    def close(self) -> None:
        if self.fd >= 0:
            _restore(self.fd, self._tty)
            os.close(self.fd)
            self.fd = -1


# --- the keyboard ------------------------------------------------------------------------------------
KEY_STEPS = (0.05, 0.05, 0.25)
"""What one key press adds: 0.05 m/s of vx or vy, 0.25 rad/s of wz (6 presses from standing to
the fastest trained forward speed, 0.3 m/s; 4 to the fastest turn, 1 rad/s)."""
KEY_HOLD_S = 0.75
"""A component holds for this long after the last key that changed it: longer than a terminal's
key-repeat delay (X11's default is 660 ms, most others 250-600 ms), so a key held down keeps it."""
KEY_DECAY = (0.25, 0.25, 1.0)
"""Then it decays linearly to zero at 0.25 m/s^2 (vx, vy) and 1 rad/s^2 (wz): from the fastest
command to standing still in 1.2 s (vx 0.3 m/s) or 1 s (wz 1 rad/s) after the hold, so that a
key stuck, a burst of queued repeats, or an SSH link that freezes without closing ends with the
robot standing, within 2 s."""
KEYS: dict[str, tuple[int, int]] = {
    "w": (0, 1),
    "s": (0, -1),
    "a": (1, 1),
    "d": (1, -1),
    "q": (2, 1),
    "e": (2, -1),
    **{f"\x1b{p}A": (0, 1) for p in "[O"},  # arrow up (ESC [ A, or ESC O A in application mode)
    **{f"\x1b{p}B": (0, -1) for p in "[O"},  # arrow down
    **{f"\x1b{p}D": (2, 1) for p in "[O"},  # arrow left: turn left
    **{f"\x1b{p}C": (2, -1) for p in "[O"},  # arrow right
}
"""Key -> (component, sign): w/s forward and back, a/d sideways left and right, q/e turn left
(counter-clockwise) and right; the arrows forward, back and turn."""
STOP_KEY = " "
"""Space: the command to zero at once (the robot stops and stands; the run goes on)."""
QUIT_KEYS = {"x": "x", "\x04": "Ctrl-D"}
"""End the run: the command ramps to zero, the robot stands, sits down and is released."""
KEYBOARD_HELP = (
    "keyboard: w/s forward/back, a/d left/right, q/e turn left/right (or the arrows), space stop, "
    "x quit (Ctrl-C also stops); the command decays to zero within 2 s unless a key refreshes it"
)


class Keyboard(CommandSource):
    """A terminal's keys (module docstring)."""

    name = "keyboard"
    live = True

    def __init__(self, fd: int, ranges: Ranges) -> None:
        super().__init__()
        if not os.isatty(fd):
            raise UsageError("--keyboard needs a terminal: its input is not one (run it in a terminal or over ssh -t)")
        self.fd, self.ranges = fd, ranges
        self._before: list | None = None
        self._closed = False
        self.values = [0.0, 0.0, 0.0]
        self._refreshed = [-math.inf] * 3
        self._last_t: float | None = None
        self._pending = ""
        self.keys = 0

    @property
    def raw(self) -> bool:
        return self._before is not None

    def _keys(self, t: float) -> None:
        if self._before is None and not self._closed:
            try:
                self._before = _raw(self.fd, keep_signals=True)
            except (termios.error, OSError) as exc:
                self.stopped = _gone("the terminal", exc if isinstance(exc, OSError) else None)
                return
        for _ in range(READS_PER_POLL):
            try:
                ready, _, _ = select.select([self.fd], [], [], 0)
                if not ready:
                    return
                data = os.read(self.fd, 1024)
            except OSError as exc:
                self.stopped = _gone("the terminal", exc)
                return
            if not data:
                self.stopped = _gone("the terminal", None)
                return
            self._pending += data.decode("latin-1")
            self._parse(t)
            if self.stopped:
                return

    def _parse(self, t: float) -> None:
        text, self._pending = self._pending, ""
        i = 0
        while i < len(text):
            if text[i] == "\x1b":
                sequence = text[i : i + 3]
                if len(sequence) < 3 and (sequence == "\x1b" or sequence[1] in "[O"):
                    self._pending = sequence  # the rest of an arrow key comes with the next read
                    return
                if sequence in KEYS:
                    self._press(KEYS[sequence], t)
                    i += 3
                    continue
                i += 1
                continue
            key = text[i].lower()
            i += 1
            self.keys += 1
            if key in QUIT_KEYS:
                self.stopped = f"quit key {QUIT_KEYS[key]} pressed on the keyboard"
                return
            if key == STOP_KEY:
                self.values = [0.0, 0.0, 0.0]
            elif key in KEYS:
                self._press(KEYS[key], t)

    def _press(self, key: tuple[int, int], t: float) -> None:
        component, sign = key
        low, high = self.ranges[component]
        value = self.values[component] + sign * KEY_STEPS[component]
        self.values[component] = min(max(round(value, 9), low), high)
        self._refreshed[component] = t

    def _decay(self, t: float) -> None:
        last = t if self._last_t is None else self._last_t
        for i, value in enumerate(self.values):
            start = max(last, self._refreshed[i] + KEY_HOLD_S)
            if value and t > start:
                fall = KEY_DECAY[i] * (t - start)
                self.values[i] = math.copysign(max(abs(value) - fall, 0.0), value)
        self._last_t = t

    def poll(self, t: float) -> Command:
        self._decay(t)
        if not self.stopped:
            self._keys(t)
        return Command(*self.values)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            _restore(self.fd, self._before)
            self._before = None
