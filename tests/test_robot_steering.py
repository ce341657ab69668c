"""Steering on the robot (issue 42): the command sources of spotbench.deploy.operator (a fixed
command, a timed sequence, a gamepad on the Linux joystick interface, a keyboard in a raw
terminal), the limits they share, and `robot run`'s loop driving the simulated robot through the
emulated PCA9685 and MPU-6050 with each of them (spotbench.evaluate.rehearsal): a turn turns the
heading by the commanded amount, a sideways step goes sideways, a stop stands still, and the
operator gone (the pad unplugged, the terminal closed, SIGHUP) ends in a ramp to zero, a stand,
a sit-down and a release. Gamepads are FIFOs and ptys fed with joystick events; the keyboard is a
pty; SIGHUP goes to a real `spotbench robot sim --keyboard` subprocess on its own pty.

The sim tests run on every steering export at hand: a tiny real PPO run's (trained here), and any
committed one (docs/*/runs/*/*-steer/seed*/export), with the same tolerances.
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import re
import signal
import subprocess
import sys
import termios
import time
import tty
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from spotbench.cli import main
from spotbench.deploy import Controller, poses
from spotbench.deploy.operator import (
    DEAD_ZONE,
    JS_EVENT,
    JS_EVENT_AXIS,
    JS_EVENT_BUTTON,
    JS_EVENT_INIT,
    JSIOCGAXES,
    JSIOCGBUTTONS,
    JSIOCGNAME,
    KEY_DECAY,
    KEY_HOLD_S,
    CommandLimiter,
    CommandLimits,
    FixedCommand,
    Gamepad,
    Keyboard,
    TimedCommands,
    parse_axes,
    stick,
)
from spotbench.deploy.steplog import SIT, WALK, read_log, replay
from spotbench.errors import UsageError
from spotbench.evaluate.rehearsal import SimClock, rehearse
from spotbench.gait.command import Command, parse_command_sequence

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = sorted(
    {
        (p.parts[-6], p.parts[-4], p.parts[-3]): str(p.relative_to(ROOT))  # study, algorithm, scenario
        for p in sorted(ROOT.glob("docs/*/runs/*/*-steer/seed*/export"), reverse=True)
    }.values()
)
"""The committed steering policies, one per algorithm (its lowest seed, so that the suite's time
does not grow with the study): every sim test below runs on each of them too."""
PLAIN = ROOT / "docs" / "verdict-study" / "runs" / "ars" / "flat-contact" / "seed4" / "export"
"""A committed export trained without commands."""
DT = 0.02
SIT_TICKS = round(poses.SIT_SECONDS / DT)
STILL_TICKS = round(0.5 / DT)
"""The stand at the zero command before the sit-down: one gait period (0.5 s)."""
HEADING_TOLERANCE = 0.25
"""Of the commanded heading change (the integral of the limited yaw-rate command): what a turn
may miss by. The steered gait itself tracks yaw rates to within ~10 % on flat ground
(CommandConfig's table); measured here, on the tiny untrained PPO policy, a 1.8 rad turn at
0.6 rad/s through the gamepad: 2.06, 1.95 and 1.94 rad (+15 %, +9 %, +8 %) on seeds 0, 1 and 2."""
SIDEWAYS_TOLERANCE = 0.25
"""Of the commanded sideways distance; measured 0.28-0.29 m for 0.3 m on seeds 0, 1 and 2 (-5 to -6 %),
0.28 m after `robot sim`'s stand-up (seed 0), drifting 0.04-0.09 m backwards meanwhile."""
STILL_DRIFT_M, STILL_TURN_RAD = 0.02, 0.03
"""How far a robot stopped may move (and turn) over its last 1.5 s of standing at the zero
command; measured under 0.001 m and 0.006 rad (seeds 0, 1, 2)."""


@pytest.fixture(scope="module", params=["tiny", *COMMITTED])
def steer_export(request, tmp_path_factory) -> Path:
    if request.param != "tiny":
        return ROOT / request.param
    from spotbench.train.export import export_run
    from spotbench.train.tiny import train_tiny

    root = tmp_path_factory.mktemp("steer")
    return export_run(train_tiny("ppo", root / "ppo", scenario="flat-no-contact-steer"), root / "export")


def _event(kind: int, number: int, value: int, ms: int = 0) -> bytes:
    return JS_EVENT.pack(ms, value, kind, number)


def axis(number: int, value: int, initial: bool = False) -> bytes:
    return _event(JS_EVENT_AXIS | (JS_EVENT_INIT if initial else 0), number, value)


def button(number: int, value: int, initial: bool = False) -> bytes:
    return _event(JS_EVENT_BUTTON | (JS_EVENT_INIT if initial else 0), number, value)


INITIAL_STATE = b"".join(axis(n, 0, True) for n in range(6)) + b"".join(button(n, 0, True) for n in range(4))
"""What a centred six-axis, four-button pad sends when it is opened."""
RANGES = ((-0.15, 0.3), (-0.15, 0.15), (-1.0, 1.0))
"""The default trained ranges (CommandConfig)."""


def deflection(fraction: float) -> int:
    """The raw axis value that reads as `fraction` of the travel beyond the dead zone."""
    return round(math.copysign(DEAD_ZONE + abs(fraction) * (1.0 - DEAD_ZONE), fraction) * 32767)


@pytest.fixture
def fifo(tmp_path):
    """A FIFO and a writer on it (opened read-write, so that opening it never blocks)."""
    path = tmp_path / "js0"
    os.mkfifo(path)
    writer = os.open(path, os.O_RDWR | os.O_NONBLOCK)
    yield path, writer
    try:
        os.close(writer)
    except OSError:
        pass


@pytest.fixture
def pty_pair():
    """(master, slave) of a pty; both closed afterwards if still open."""
    master, slave = os.openpty()
    yield master, slave
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


# --- the limits --------------------------------------------------------------------------------------
def test_every_command_is_clipped_to_the_trained_ranges_and_slew_limited():
    limiter = CommandLimiter(CommandLimits(RANGES, (0.4, 0.4, 2.5)), DT)
    out = [limiter.step(Command(1.0, -1.0, 3.0)) for _ in range(60)]
    assert limiter.clipped == 60
    np.testing.assert_allclose(out[0], (0.4 * DT, -0.4 * DT, 2.5 * DT))
    np.testing.assert_allclose(out[-1], (0.3, -0.15, 1.0))  # the range's ends, reached at the slew rates
    first = [next(i for i, c in enumerate(out) if c[k] == end) for k, end in enumerate((0.3, -0.15, 1.0))]
    assert first == [math.ceil(0.3 / 0.4 / DT) - 1, math.ceil(0.15 / 0.4 / DT) - 1, math.ceil(1.0 / 2.5 / DT) - 1]
    steps = np.abs(np.diff(np.array(out), axis=0))
    assert (steps <= np.array([0.4, 0.4, 2.5]) * DT + 1e-12).all()
    limiter.step(Command())
    assert limiter.clipped == 60  # inside the ranges: not clipped


def test_a_steering_exports_limits_are_its_ranges_and_its_gaits_slew_rates(steer_export):
    limits = CommandLimits.of(Controller.load(steer_export))
    assert limits.ranges == RANGES and limits.accel == (0.4, 0.4, 2.5)
    with pytest.raises(ValueError, match="trained without commands"):
        CommandLimits.of(Controller.load(PLAIN))


def test_fixed_and_timed_commands_refuse_commands_outside_the_trained_ranges():
    assert FixedCommand(Command(0.2, 0.0, 0.5), RANGES).poll(3.0) == Command(0.2, 0.0, 0.5)
    timed = TimedCommands(parse_command_sequence("0.2,0,0@0 0,0,0.6@2"), RANGES)
    assert [timed.poll(t) for t in (-1.0, 0.0, 1.99, 2.0, 50.0)] == [Command(0.2)] * 3 + [Command(0, 0, 0.6)] * 2
    with pytest.raises(UsageError) as err:
        FixedCommand(Command(0.5, 0.0, 0.0), RANGES)
    assert "vx 0.5 m/s is outside the range the policy was trained on, [-0.15, 0.3] m/s" in _one_line(err)
    with pytest.raises(UsageError, match="wz 2 rad/s"):
        TimedCommands(parse_command_sequence("0,0,0@0 0,0,2@1"), RANGES)


# --- the gamepad -------------------------------------------------------------------------------------
def test_the_axes_map_to_the_trained_ranges_past_the_dead_zone():
    assert parse_axes("-1,-0,-3").axes == (1, 0, 3) and parse_axes("-1,-0,-3").inverted == (True, True, True)
    assert parse_axes("2, 5,-4").inverted == (False, False, True)
    for bad, words in (("1,2", "not VX,VY,WZ"), ("a,b,c", "not VX,VY,WZ"), ("1,1,3", "one axis to two"), ("²,0,1", "")):
        with pytest.raises(UsageError) as err:
            parse_axes(bad)
        assert words in _one_line(err)
    assert stick(0) == stick(round(DEAD_ZONE * 32767)) == stick(-round(DEAD_ZONE * 32767)) == 0.0
    assert stick(32767) == 1.0 and stick(-32768) == -1.0 and stick(deflection(0.5)) == pytest.approx(0.5, abs=1e-4)


def test_the_joystick_ioctls_are_linux_joystick_hs():
    assert (JSIOCGAXES, JSIOCGBUTTONS, JSIOCGNAME) == (0x80016A11, 0x80016A12, 0x80806A13)  # JSIOCGNAME(128)
    assert JS_EVENT.size == 8


def test_a_gamepad_unplugged_says_so(fifo, monkeypatch):
    """ENODEV is what reading a joystick device gives once the kernel has removed it; no FIFO or pty
    can give it, so the read is made to fail here."""
    path, writer = fifo
    os.write(writer, INITIAL_STATE)
    pad = Gamepad.open(str(path), RANGES)

    def unplugged(fd: int, n: int) -> bytes:
        raise OSError(errno.ENODEV, os.strerror(errno.ENODEV))

    monkeypatch.setattr(os, "read", unplugged)
    pad.poll(0.0)
    monkeypatch.undo()
    pad.close()
    assert pad.stopped == f"the gamepad {path} is gone (No such device: unplugged, or out of range)"


def test_a_gamepad_on_a_fifo_reads_joystick_events(fifo):
    path, writer = fifo
    os.write(writer, INITIAL_STATE)
    pad = Gamepad.open(str(path), RANGES)
    try:
        assert pad.kind == "FIFO" and pad.events == len(INITIAL_STATE) // 8 and pad.poll(0.0) == Command()
        # left stick full forward (axis 1 negative) and half left (axis 0 negative), right stick full right
        os.write(writer, axis(1, -32767) + axis(0, deflection(-0.5)) + axis(3, 32767))
        np.testing.assert_allclose(pad.poll(0.1), (0.3, 0.075, -1.0), atol=1e-4)
        os.write(writer, axis(1, 32767) + axis(0, round(0.1 * 32767)) + axis(3, 0))  # back; inside the dead zone
        np.testing.assert_allclose(pad.poll(0.2), (-0.15, 0.0, 0.0), atol=1e-9)
        event = axis(1, deflection(-0.5))  # one event split over two writes
        os.write(writer, event[:3])
        assert pad.poll(0.3).vx == -0.15
        os.write(writer, event[3:] + axis(2, 32767) + button(0, 1))  # an axis and a button not mapped
        assert pad.poll(0.4).vx == pytest.approx(0.15, abs=1e-4) and not pad.stopped
        os.write(writer, button(1, 1))
        pad.poll(0.5)
        assert pad.stopped == f"stop button 1 pressed on the gamepad {path}"
    finally:
        pad.close()


def test_a_stick_held_when_the_pad_connects_is_ignored_until_let_go(fifo):
    path, writer = fifo
    os.write(writer, INITIAL_STATE[:8] + axis(1, -32767, True) + INITIAL_STATE[16:])
    pad = Gamepad.open(str(path), RANGES)
    try:
        assert pad.poll(0.0) == Command() and not pad.armed
        os.write(writer, axis(1, -30000))
        assert pad.poll(0.1) == Command()
        os.write(writer, axis(1, 0) + axis(1, -32767))
        assert pad.poll(0.2) == Command(0.3, 0.0, 0.0) and pad.armed
    finally:
        pad.close()


def test_a_gamepad_whose_writer_goes_away_is_the_operator_gone(fifo):
    path, writer = fifo
    os.write(writer, INITIAL_STATE + axis(3, -32767))
    pad = Gamepad.open(str(path), RANGES)
    assert pad.poll(0.0).wz == 1.0
    os.close(writer)
    pad.poll(0.1)
    assert pad.stopped == f"the gamepad {path} closed (end of file)"
    pad.close()
    pad.close()  # idempotent


def test_a_gamepad_on_a_pty_is_put_in_raw_mode_and_restored(pty_pair):
    master, slave = pty_pair
    tty.setraw(slave)  # the feeder's side: what it writes before the reader opens must arrive as it is
    os.write(master, INITIAL_STATE)
    name = os.ttyname(slave)
    pad = Gamepad.open(name, RANGES)
    try:
        assert pad.kind == "pty"
        # 0x0D03 and 0x1311: CR, Ctrl-C, XON and XOFF bytes, which a terminal's line discipline would eat
        os.write(master, axis(1, 0x0D03) + axis(0, -0x1311))
        pad.poll(0.0)
        assert pad.values[:2] == [0x0D03, -0x1311] and not pad.stopped
        os.close(master)
        pad.poll(0.1)
        assert pad.stopped.startswith(f"the gamepad {name} ")
        assert pad.stopped.endswith(("closed (end of file)", "is gone (Input/output error)"))
    finally:
        pad.close()


def test_a_missing_device_or_one_that_is_no_joystick_is_refused_in_one_line(tmp_path, fifo):
    for path, words in (
        (tmp_path / "js9", "no such device"),
        (Path("/dev/null"), "is not a joystick (JSIOCGAXES: Inappropriate ioctl for device"),
        (tmp_path, "is not a joystick (not a device, FIFO or pty"),
    ):
        with pytest.raises(UsageError) as err:
            Gamepad.open(str(path), RANGES)
        assert f"--gamepad {path}" in _one_line(err) and words in str(err.value)
    regular = tmp_path / "events"
    regular.write_bytes(INITIAL_STATE)
    with pytest.raises(UsageError, match="is not a joystick"):
        Gamepad.open(str(regular), RANGES)
    silent, _ = fifo  # a writer that sends nothing
    with pytest.raises(UsageError) as err:
        Gamepad.open(str(silent), RANGES, wait_s=0.1)
    assert "sent nothing within 0.1 s" in _one_line(err)


# --- the keyboard ------------------------------------------------------------------------------------
def test_the_keyboard_steps_the_command_and_decays_it_unless_refreshed(pty_pair):
    master, slave = pty_pair
    before = termios.tcgetattr(slave)
    keys = Keyboard(slave, RANGES)
    assert not keys.raw  # raw only once the loop polls it
    assert keys.poll(0.0) == Command() and keys.raw
    attrs = termios.tcgetattr(slave)
    assert not attrs[3] & (termios.ECHO | termios.ICANON) and attrs[3] & termios.ISIG  # Ctrl-C stays SIGINT
    assert attrs[6][termios.VSUSP] == attrs[6][termios.VQUIT] == b"\0" and not attrs[0] & termios.IXON
    os.write(master, b"wwwa\x1b[D")  # three steps forward, one left, arrow left: turn left
    assert keys.poll(1.0) == pytest.approx(Command(0.15, 0.05, 0.25))
    os.write(master, b"w" * 40 + b"dd")  # held: never past the trained range
    assert keys.poll(1.5) == pytest.approx(Command(0.3, -0.05, 0.25))
    # vx, vy refreshed at 1.5 s, wz at 1.0 s: each holds KEY_HOLD_S, then decays at KEY_DECAY
    assert keys.poll(1.0 + KEY_HOLD_S) == pytest.approx(Command(0.3, -0.05, 0.25))
    # 0.2 s into vx's and vy's decay, 0.7 s into wz's
    assert keys.poll(1.5 + KEY_HOLD_S + 0.2) == pytest.approx(Command(0.3 - 0.2 * KEY_DECAY[0], 0.0, 0.0))
    assert keys.poll(1.5 + KEY_HOLD_S + 0.3 / KEY_DECAY[0] + 0.01) == Command()  # standing within 2 s of the last key
    os.write(master, b"wq \x1b")
    assert keys.poll(5.0) == Command() and not keys.stopped  # space: zero at once
    os.write(master, b"[A")  # the rest of an arrow key split over two reads
    assert keys.poll(5.1) == pytest.approx(Command(0.05, 0.0, 0.0))
    os.write(master, b"x")
    keys.poll(5.2)
    assert keys.stopped == "quit key x pressed on the keyboard"
    keys.close()
    assert termios.tcgetattr(slave) == before  # restored exactly


def test_the_keyboard_knows_when_its_terminal_closes(pty_pair):
    master, slave = pty_pair
    keys = Keyboard(slave, RANGES)
    keys.poll(0.0)
    os.close(master)
    keys.poll(0.1)
    assert keys.stopped in ("the terminal closed (end of file)", "the terminal is gone (Input/output error)")
    keys.close()  # a terminal that is gone: nothing to restore, no error
    read, write = os.pipe()
    try:
        with pytest.raises(UsageError) as err:
            Keyboard(read, RANGES)
        assert "--keyboard needs a terminal" in _one_line(err)
    finally:
        os.close(read)
        os.close(write)


# --- end to end on the simulated robot ---------------------------------------------------------------
class _Feeding(SimClock):
    """Runs planned actions (write joystick events or keys, close a device) at simulated times."""

    plan: list[tuple[float, Callable[[], object]]] = []

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t)
        while self.plan and self.now() >= self.plan[0][0]:
            self.plan.pop(0)[1]()


def _run(export: Path, source, plan=(), seconds: float | None = 10.0, **kwargs):
    _Feeding.plan = sorted(plan, key=lambda p: p[0])
    return rehearse(
        Controller.load(export), seed=kwargs.pop("seed", 0), seconds=seconds, start="stand", source=source,
        clock_type=_Feeding, real_time=False, **kwargs,
    )  # fmt: skip


def _stopped_safely(r, reason: str) -> None:
    """The run ended for `reason` with a ramp to zero, a stand at zero, the whole sit-down and the
    release."""
    log = r.result.log
    phase, command, source = log.column("phase"), log.column("command"), log.column("source")
    walk = np.flatnonzero(phase == WALK)
    assert r.result.reason == reason and not r.fell and not r.result.failed
    assert (source[walk[-STILL_TICKS:]] == "stop").all() and (command[walk[-STILL_TICKS:]] == 0).all()
    ramp = walk[source[walk] == "stop"]
    assert np.all(np.abs(np.diff(command[ramp[0] - 1 : ramp[-1] + 1], axis=0)) <= np.array([0.4, 0.4, 2.5]) * DT + 1e-9)
    assert (phase[walk[-1] + 1 :] == SIT).sum() == SIT_TICKS and phase[-1] == SIT
    assert r.result.released and all(math.isnan(r.pca.pulse_us(ch)) for ch in range(16))


def test_a_turn_on_the_gamepad_turns_the_heading_by_the_commanded_amount(steer_export, fifo, tmp_path):
    """Right stick left at 0.6 of its travel (wz 0.6 rad/s) for 3 s of the walk, then centred;
    the stop button ends it. The heading change is the limited command's integral within
    HEADING_TOLERANCE; the log replays with its commands, and not with other ones."""
    path, writer = fifo
    os.write(writer, INITIAL_STATE)
    pad = Gamepad.open(str(path), RANGES)
    plan = [
        (1.5, lambda: os.write(writer, axis(3, deflection(-0.6)))),
        (4.5, lambda: os.write(writer, axis(3, 0))),
        (5.5, lambda: os.write(writer, button(1, 1))),
    ]
    r = _run(steer_export, pad, plan, log_path=tmp_path / "turn.npz")
    _stopped_safely(r, f"stop button 1 pressed on the gamepad {path}")
    log = r.result.log
    walk = log.column("phase") == WALK
    commanded = float(log.column("command")[walk, 2].sum() * DT)
    assert commanded == pytest.approx(0.6 * 3.0, abs=0.03)
    forward, left, turned = r.walked()
    assert abs(turned - commanded) < HEADING_TOLERANCE * commanded, (turned, commanded)
    assert math.hypot(forward, left) < 0.15  # a turn in place
    assert r.result.command_source == pad.name and r.result.clipped == 0 and pad.fd == -1  # closed
    saved = read_log(tmp_path / "turn.npz")
    assert saved["command_source"].item() == pad.name and set(saved["source"][walk]) == {pad.name, "stop"}
    assert replay(saved, Controller.load(steer_export)).agrees
    saved["command"][walk.nonzero()[0][100]] += np.array([0.0, 0.0, 0.3])
    assert not replay(saved, Controller.load(steer_export)).agrees  # the logged commands are what replays


def test_a_sideways_step_moves_it_sideways_and_robot_sim_replays(steer_export, tmp_path, capsys):
    """`robot sim --commands`: 0.1 m/s to the left for 3 s (the robot stands up first, as `robot
    run` does), then stop; the sideways distance is the limited command's integral within
    SIDEWAYS_TOLERANCE, and `robot replay` reproduces the log with its commands."""
    log = tmp_path / "side.npz"
    argv = ["robot", "sim", str(steer_export), "--commands", "0,0.1,0@0 0,0,0@3", "--seconds", "4", "--log", str(log)]
    code = main(argv)
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0, out
    assert "stopped: walked the 4 s asked for; servos released (full-off)" in out[-1]
    assert out[-1].endswith("; commands: timed commands 0,0.1,0@0 0,0,0@3, 0 clipped")
    axes = re.search(r"body axes: ([-+.\d]+) m forward, ([-+.\d]+) m left, turned ([-+.\d]+) rad", out[-2])
    assert axes is not None, out[-2]
    forward, left, turned = (float(v) for v in axes.groups())
    saved = read_log(log)
    walk = saved["phase"] == WALK
    commanded = float(saved["command"][walk, 1].sum() * DT)
    assert commanded == pytest.approx(0.3, abs=0.01)
    assert abs(left - commanded) < SIDEWAYS_TOLERANCE * commanded and abs(forward) < 0.5 * left, (forward, left)
    assert main(["robot", "replay", str(log), str(steer_export)]) == 0
    replayed = capsys.readouterr().out.strip().splitlines()
    assert "; commands: timed commands 0,0.1,0@0 0,0,0@3; " in replayed[0] and replayed[-1] == "reproduced"


def test_a_stop_stands_it_still(steer_export):
    r = _run(steer_export, TimedCommands(parse_command_sequence("0.2,0,0@0 0,0,0@1.5")), seconds=4.0)
    _stopped_safely(r, "walked the 4 s asked for")
    log = r.result.log
    walk = np.flatnonzero(log.column("phase") == WALK)
    still = walk[log.column("time")[walk] - log.column("time")[walk[0]] >= 3.0]  # 1 s after the ramp to zero
    assert len(still) == 75 and (log.column("command")[still] == 0).all()
    moved = r.path[still[-1]] - r.path[still[0]]
    assert math.hypot(*moved[:2]) < STILL_DRIFT_M and abs(moved[2]) < STILL_TURN_RAD, moved
    assert r.walked()[0] > 0.2  # it did walk first


@pytest.mark.parametrize("kind", ["fifo", "pty"])
def test_unplugging_the_pad_ramps_down_stands_sits_and_releases(steer_export, kind, fifo, pty_pair):
    if kind == "fifo":
        path, writer = fifo
        name, unplug = str(path), lambda: os.close(writer)
    else:
        writer, slave = pty_pair
        tty.setraw(slave)
        name, unplug = os.ttyname(slave), lambda: os.close(writer)
    os.write(writer, INITIAL_STATE)
    pad = Gamepad.open(name, RANGES)
    plan = [(1.2, lambda: os.write(writer, axis(1, -32767) + axis(3, deflection(-0.5)))), (3.0, unplug)]
    r = _run(steer_export, pad, plan)
    gone = r.result.reason
    assert gone in (f"the gamepad {name} closed (end of file)", f"the gamepad {name} is gone (Input/output error)")
    _stopped_safely(r, gone)
    command = r.result.log.column("command")
    assert np.nanmax(command[:, 0]) == pytest.approx(0.3) and np.nanmax(command[:, 2]) == pytest.approx(0.5, abs=1e-3)


def test_the_keyboard_drives_it_and_closing_its_terminal_stops_it(steer_export, pty_pair):
    master, slave = pty_pair
    keys = Keyboard(slave, RANGES)
    plan = [
        (1.2, lambda: os.write(master, b"www")),
        (2.0, lambda: os.write(master, b"q")),
        (3.5, lambda: os.close(master)),
    ]
    r = _run(steer_export, keys, plan)
    assert r.result.reason in ("the terminal closed (end of file)", "the terminal is gone (Input/output error)")
    _stopped_safely(r, r.result.reason)
    log = r.result.log
    asked, time_ = log.column("asked"), log.column("time")
    assert np.nanmax(asked[:, 0]) == pytest.approx(0.15) and np.nanmax(asked[:, 2]) == pytest.approx(0.25)
    # vx held KEY_HOLD_S after its keys, then decaying at KEY_DECAY: the decay is in the log
    pressed = time_[np.argmax(asked[:, 0] > 0)]
    later = np.flatnonzero(time_ >= pressed + KEY_HOLD_S + 0.2)[0]
    assert asked[later, 0] == pytest.approx(0.15 - KEY_DECAY[0] * (time_[later] - pressed - KEY_HOLD_S), abs=1e-9)


def test_the_quit_key_sits_it_down_and_restores_the_terminal(steer_export, pty_pair):
    master, slave = pty_pair
    before = termios.tcgetattr(slave)
    r = _run(
        steer_export,
        Keyboard(slave, RANGES),
        [(1.2, lambda: os.write(master, b"ww")), (2.0, lambda: os.write(master, b"x"))],
    )
    _stopped_safely(r, "quit key x pressed on the keyboard")
    assert termios.tcgetattr(slave) == before


def test_a_dry_run_shows_the_gamepads_command_and_drives_no_servo(steer_export, fifo):
    path, writer = fifo
    os.write(writer, INITIAL_STATE + axis(1, -32767))
    pad = Gamepad.open(str(path), RANGES)
    r = rehearse(Controller.load(steer_export), seconds=1.2, dry_run=True, source=pad, real_time=False)
    assert r.result.reason == "read for 1.2 s" and not r.robot.pulses_seen  # slewed to 0.3 m/s in 0.75 s
    assert r.lines[-1].endswith(" command +0.30 +0.00 +0.00") and r.lines[1].endswith(" command +0.01 +0.00 +0.00")


# --- SIGHUP: `robot sim --keyboard` in a terminal of its own -----------------------------------------
def _in_terminal(argv: list[str], tmp_path: Path) -> tuple[subprocess.Popen, int, int, list]:
    """`python -m spotbench.cli ARGV` with a new pty as its controlling terminal and its input (its
    output to files, which outlive the terminal); returns it, the pty's master and slave, and the
    terminal's attributes before."""
    master, slave = os.openpty()
    before = termios.tcgetattr(slave)
    with open(tmp_path / "out.txt", "w") as out, open(tmp_path / "err.txt", "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "spotbench.cli", *argv],
            stdin=slave,
            stdout=out,
            stderr=err,
            start_new_session=True,
            preexec_fn=lambda: fcntl.ioctl(0, termios.TIOCSCTTY, 0),
            cwd=ROOT,
        )
    deadline = time.time() + 180
    while termios.tcgetattr(slave)[3] & termios.ECHO:  # raw mode: the loop has started polling the keys
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            raise AssertionError(f"never went raw: {(tmp_path / 'err.txt').read_text()}")
        time.sleep(0.05)
    return proc, master, slave, before


def _ended(proc: subprocess.Popen, tmp_path: Path) -> dict:
    try:
        assert proc.wait(timeout=60) == 0, (tmp_path / "err.txt").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
    return read_log(tmp_path / "run.npz")


@pytest.mark.parametrize("hangup", ["SIGHUP", "terminal closed"])
def test_a_hangup_sits_a_keyboard_driven_robot_down_and_releases_it(steer_export, tmp_path, hangup):
    """SIGHUP sent to the command, or its terminal closed (the kernel then sends SIGHUP, and the
    keys read end of file): either way it stops, sits down and releases, and SIGHUP leaves the
    terminal as it found it."""
    argv = ["robot", "sim", str(steer_export), "--keyboard", "--seconds", "60", "--log", str(tmp_path / "run.npz")]
    proc, master, slave, before = _in_terminal(argv, tmp_path)
    try:
        os.write(master, b"w")
        time.sleep(3.0)
        if hangup == "SIGHUP":
            os.kill(proc.pid, signal.SIGHUP)
        else:
            os.close(master)
        log = _ended(proc, tmp_path)
        reason = log["reason"].item()
        if hangup == "SIGHUP":
            assert reason.startswith("SIGHUP (the terminal hung up) during the "), reason
            assert termios.tcgetattr(slave) == before  # raw mode left
        else:
            assert reason.startswith(("SIGHUP (the terminal hung up) during the ", "the terminal ")), reason
        assert log["release"].item() == "full-off" and log["phase"][-1] == SIT
        assert (log["phase"] == SIT).sum() == SIT_TICKS and np.nanmax(log["asked"][:, 0]) == pytest.approx(0.05)
        assert "stopped: " + reason in (tmp_path / "out.txt").read_text()
    finally:
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass


# --- refusals, before any servo moves ------------------------------------------------------------------
def test_bad_command_sources_are_refused_in_one_line(steer_export, tmp_path, capsys):
    steer, plain = str(steer_export), str(PLAIN)
    for args, words in (
        (["robot", "sim", steer, "--gamepad", str(tmp_path / "js0")], "no such device"),
        (["robot", "sim", steer, "--gamepad", "/dev/null"], "/dev/null is not a joystick"),
        (["robot", "sim", steer, "--gamepad", "/dev/null", "--keyboard"], "not allowed with argument"),
        (["robot", "sim", steer, "--command", "0.1,0,0", "--commands", "0,0,0@0"], "not allowed with argument"),
        (["robot", "run", plain, "--dry-run", "--keyboard"], "was trained without commands and takes none"),
        (["robot", "run", plain, "--dry-run", "--gamepad", "/dev/null"], "--gamepad: "),
        (["robot", "sim", plain, "--commands", "0.1,0,0@0"], "was trained without commands"),
        (["robot", "sim", steer], "steers by a velocity command: give --command"),
        (["robot", "run", steer], "steers by a velocity command"),
        (["robot", "sim", steer, "--command", "0.5,0,0"], "vx 0.5 m/s is outside the range"),
        (["robot", "sim", steer, "--commands", "0,0,0@1"], "must start at 0 s"),
        (["robot", "sim", steer, "--command", "0.1,0,0", "--axes", "1,0,3"], "--axes maps a gamepad's controls"),
        (["robot", "sim", steer, "--gamepad", "/dev/null", "--axes", "1,1,3"], "maps one axis to two"),
        (["robot", "sim", steer, "--gamepad", "/dev/null", "--stop-button", "x"], "not a joystick button number"),
    ):
        assert main(args) == 2, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], (args, lines)


ROBOT_IMPORTS = """
import sys
ALLOWED = {"numpy", "spotbench"}
class Block:
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if top not in sys.stdlib_module_names and top not in ALLOWED and not top.startswith("_"):
            raise ImportError(name)
sys.meta_path.insert(0, Block())
from spotbench.deploy import operator, runtime
heavy = {m.split(".")[0] for m in sys.modules} - set(sys.stdlib_module_names) - ALLOWED
print(sorted(h for h in heavy if not h.startswith("_")))
"""


def test_the_operator_module_needs_nothing_but_the_standard_library_and_numpy(tmp_path):
    script = tmp_path / "robot.py"
    script.write_text(ROBOT_IMPORTS)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stderr
