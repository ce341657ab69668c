"""`spotbench robot run`: the whole job on the robot, after the I2C bus is open.

In order: find the PCA9685 (a read, no output changes) and the IMU (WHO_AM_I, configuration;
its readings turned into the body frame by --mount and, when the export holds one, the level
rotation `robot level` measured, spotbench.deploy.level); calibrate the gyro with the robot
lying still, and refuse to go on if it does not lie level (a wrong --mount reads as a tilted
robot); start the PCA9685; stand up (a blend from the rest pose to the policy's stand pose over
STAND_SECONDS); run the policy at the export's control period; sit down (a blend back to the rest
pose over SIT_SECONDS); release every servo (PCA9685 full-off: the servos stop holding). Every
tick runs on the fixed-rate schedule (spotbench.deploy.schedule) and reads the IMU, so the
attitude filter and the tilt check run from the first stand-up step.

What ends the walk, each with a one-line reason: the --seconds asked for; SIGINT (Ctrl-C),
SIGTERM or SIGHUP (the terminal hung up: an SSH session that dropped; left ignored under nohup);
the operator gone or a stop button or quit key (spotbench.deploy.operator); roll or pitch beyond
the tilt at which the training ended an episode as a fall (the export's termination.max_tilt);
the IMU silent for MAX_SILENCE_S (spotbench.deploy.i2c: a read failing twice before that holds
the last reading for the tick, the tilt check included). Each of them sits the robot down
first; a second SIGINT or SIGTERM during the sit-down releases the servos at once (a repeated
SIGHUP does not: the shell passes the hangup on too). A channel whose write fails holds its last
pulse; one silent for MAX_SILENCE_S ends the run at once, since the sit-down could not be
trusted. Whatever else happens (an exception), the servos are released on the way out: OE raised
where the board's OE pin is wired (spotbench.deploy.output_enable; it needs no I2C, but holds
only while this process does), and the full-off write, tried RELEASE_ATTEMPTS times
RELEASE_INTERVAL_S apart; a full-off write that never got through, or an OE pin that failed, is
said in the summary, and the command exits non-zero. Every pulse sent is clipped to the
calibration's limits (Calibration.pulse_widths) before it reaches the chip.

A steering export (one that takes a velocity command) walks to the command of its source
(spotbench.deploy.operator: a fixed command, a timed sequence, a gamepad, a keyboard; the zero
command when none is given), polled every tick from the stand-up on with the walk's time, and
passed through the shared CommandLimiter (the trained ranges, the gait's slew rates) into the
controller. A stop during its walk that is not a fall or an outage (the --seconds, a signal, the
operator gone, a stop button or key) first ramps the command to zero at the slew rates, stands
one gait period (every foot back on its neutral point), then sits down; a SIGINT or SIGTERM
during that ramp sits it down at once. The source is closed (a terminal's mode restored) on
every way out.

The same function drives the simulator in the rehearsal (spotbench.evaluate.rehearsal), through
an emulated bus and the simulator's clock: nothing here knows which.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from spotbench.deploy import poses
from spotbench.deploy.bundle import LEVEL_FILE, SPEC_FILE, ExportError, read_json
from spotbench.deploy.clock import Clock, sleep_for
from spotbench.deploy.controller import Controller
from spotbench.deploy.feet import Feet
from spotbench.deploy.i2c import HardwareError, I2CBus, RetryingBus, Silence
from spotbench.deploy.imu import BodyImu, ImuReading
from spotbench.deploy.level import rotation_angle
from spotbench.deploy.mpu6050 import DEFAULT_ADDRESS as IMU_ADDRESS
from spotbench.deploy.operator import CommandLimiter, CommandLimits, CommandSource, FixedCommand
from spotbench.deploy.output_enable import OutputEnable
from spotbench.deploy.pca9685 import DEFAULT_ADDRESS as PCA_ADDRESS
from spotbench.deploy.pca9685 import Pca9685
from spotbench.deploy.schedule import Schedule, Tick
from spotbench.deploy.steplog import DRY_RUN, SIT, STAND, WALK, StepLog
from spotbench.errors import UsageError
from spotbench.gait.command import Command

DRY_RUN_PRINT_S = 0.5
"""--dry-run prints the sensors twice a second."""
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
ESCALATING = ("SIGINT", "SIGTERM")
"""Signals that, repeated during a stop, hurry it (a person pressing Ctrl-C again, a service
manager insisting); a repeated SIGHUP is the same hangup passed on by the shell."""
RELEASE_ATTEMPTS = 10
RELEASE_INTERVAL_S = 0.1
"""Tries of the full-off write, this far apart (about 1 s in all), before the run says the
servos may still hold: the release is the one write that must get through, and a bus that has
just gone silent may come back (a brown-out, a reset chip)."""


def termination_tilt(controller: Controller, override: float | None = None, export_dir: Path | None = None) -> float:
    """The roll/pitch (rad) past which the training called the robot fallen: controller.json's
    termination.max_tilt, or, for an export made before controller.json recorded it, that of the
    run's config.json beside it (a study run's export/ sits in the run directory, as every
    committed export of docs/verdict-study does); else `override` (--max-tilt) is needed. A limit
    looser than the training's is refused."""
    trained = controller.spec.get("termination", {}).get("max_tilt")
    beside = None if export_dir is None else Path(export_dir).parent / "config.json"
    if trained is None and beside is not None and beside.is_file():
        trained = read_json(beside).get("env", {}).get("termination", {}).get("max_tilt")
    if trained is None and override is None:
        raise ExportError(
            f"{SPEC_FILE} predates the recorded termination tilt: re-export the run (spotbench export) or pass "
            "--max-tilt RAD, the max_tilt of the run's config.json (env.termination)"
        )
    if trained is not None and override is not None and override > float(trained):
        raise UsageError(f"--max-tilt {override} is looser than the {trained} rad the policy was trained to fall at")
    return float(override if override is not None else trained)


def sensor_segments(controller: Controller) -> list[str]:
    """The readings the policy needs from the robot's sensors (imu, contacts, ...)."""
    return list(controller.readings(np.zeros(controller.observation_dim)))


def check_source(controller: Controller, source: CommandSource | None) -> CommandSource | None:
    """The command source a run uses: refused for an export that takes no command; the zero
    command for a steering export given none."""
    if source is not None and not controller.takes_command:
        raise UsageError(
            f"{source.name}: this export was trained without commands and takes none "
            "(a steering export comes from a *-steer scenario)"
        )
    if source is None and controller.takes_command:
        return FixedCommand(Command())
    return source


def check_feet(controller: Controller, has_feet: bool) -> None:
    """A contact policy needs foot switches; a policy that reads servo positions cannot run on
    hobby servos."""
    needed = sensor_segments(controller)
    unknown = sorted(set(needed) - {"imu", "contacts"})
    if unknown:
        raise UsageError(f"this policy reads {', '.join(unknown)}, which hobby servos cannot report")
    if "contacts" in needed and not has_feet:
        raise UsageError("this policy was trained with foot contacts: connect the foot switches and pass --feet")


@dataclass(frozen=True)
class RunOptions:
    max_tilt: float
    seconds: float | None = None
    """Walking time; None walks until a signal or a fall."""
    pca_address: int = PCA_ADDRESS
    imu_address: int = IMU_ADDRESS
    bus_number: int | None = None
    """For the messages only (the bus is passed open)."""
    mount: np.ndarray = field(default_factory=lambda: np.eye(3))
    level: np.ndarray | None = None
    """The level rotation of `robot level` (spotbench.deploy.level), applied after `mount`: the
    chip's readings reach the body frame through level @ mount. None: no level calibration."""
    stand_seconds: float = poses.STAND_SECONDS
    sit_seconds: float = poses.SIT_SECONDS


@dataclass
class RunResult:
    reason: str
    fell: bool = False
    chip: str = ""
    steps: int = 0
    walk_steps: int = 0
    overruns: int = 0
    held: int = 0
    missed: int = 0
    released: bool = False
    release: str = ""
    """How the servos were released: "full-off", or "full-off, OE high" with the OE pin."""
    release_error: str = ""
    """Why the full-off write got through none of its RELEASE_ATTEMPTS (OE raised or not, since
    OE holds the outputs off only while this process holds its line); empty when it got through."""
    oe_error: str = ""
    """Why the OE pin could not be raised at the release; empty when it was, or is not wired."""
    retries: int = 0
    """Block transfers that needed their second try (spotbench.deploy.i2c.RetryingBus)."""
    imu_misses: int = 0
    """Ticks whose IMU read failed (the last reading held)."""
    write_misses: int = 0
    """Ticks whose frame of pulse writes failed on some channel (those held the last pulse)."""
    outage: bool = False
    """A chip stayed silent for MAX_SILENCE_S and ended the walk."""
    log: StepLog = field(default_factory=StepLog)
    command_source: str = ""
    """Where a steering export's commands came from (CommandSource.name); empty for an export
    that takes none."""
    clipped: int = 0
    """Commands asked outside the trained ranges, clipped to them (CommandLimiter)."""

    @property
    def failed(self) -> bool:
        """It ended by a fall, an outage or a failed release or OE pin (the command's exit status
        is 1)."""
        return self.fell or self.outage or bool(self.release_error or self.oe_error)

    def summary(self) -> str:
        """One line: why it stopped, and how the loop kept its time."""
        compute = self.log.column("compute") if self.log.rows else np.zeros(1)
        period = self.log.column("period")[1:] if len(self.log.rows) > 1 else np.full(1, math.nan)
        if self.release_error:
            servos = f"THE RELEASE FAILED ({self.release_error}): the servos may still hold, cut their power"
        else:
            servos = f"servos released ({self.release})" if self.released else "no servo was driven"
        if self.oe_error:
            servos += f"; THE OE PIN FAILED ({self.oe_error}): check its line"
        return (
            f"stopped: {self.reason}; {servos}; {self.steps} steps ({self.walk_steps} walking), "
            f"{self.overruns} overruns, {self.held} held, {self.missed} missed; I2C: {self.retries} transfers "
            f"retried, failed twice in {self.imu_misses} IMU reads and {self.write_misses} servo frames; "
            f"compute median {1e3 * float(np.median(compute)):.2f} ms, max {1e3 * float(compute.max()):.2f} ms; "
            f"period mean {1e3 * float(np.mean(period)):.2f} ms, max {1e3 * float(np.max(period)):.2f} ms"
            + (f"; commands: {self.command_source}, {self.clipped} clipped" if self.command_source else "")
        )


class StopSignals:
    """SIGINT, SIGTERM and SIGHUP, while installed, are requests to stop, counted, not exceptions:
    the loop decides what a stop means in each phase. A SIGHUP ignored when they are installed
    (nohup) stays ignored."""

    def __init__(self) -> None:
        self.received: list[str] = []

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self.received.append(signal.Signals(signum).name)

    @contextmanager
    def installed(self) -> Iterator[StopSignals]:
        previous = {}
        try:
            for sig in STOP_SIGNALS:
                if sig == signal.SIGHUP and signal.getsignal(sig) == signal.SIG_IGN:
                    continue
                previous[sig] = signal.signal(sig, self._on_signal)
        except ValueError:  # not the main thread: Ctrl-C stays an exception, which still releases
            pass
        try:
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def _describe_signal(name: str) -> str:
    return {"SIGINT": "SIGINT (Ctrl-C)", "SIGHUP": "SIGHUP (the terminal hung up)"}.get(name, name)


def _start_imu(bus: I2CBus, options: RunOptions, clock: Clock, dt: float) -> BodyImu:
    mount = options.mount if options.level is None else options.level @ options.mount
    return BodyImu.start(bus, mount, clock, dt, options.imu_address, options.bus_number)


def _level_meta(options: RunOptions) -> dict[str, Any]:
    """The step log's record of the mounting: --mount's rotation and the level rotation on top
    (the identity without a level calibration)."""
    return {"mount": options.mount, "level": np.eye(3) if options.level is None else options.level}


def _level_text(options: RunOptions) -> str:
    if options.level is None:
        return f"no level calibration (no {LEVEL_FILE}: spotbench robot level writes one)"
    return f"level calibration {LEVEL_FILE} applied (corrects a {rotation_angle(options.level):.3f} rad tilt)"


def _check_level(roll: float, pitch: float, max_tilt: float) -> None:
    if max(abs(roll), abs(pitch)) > max_tilt:
        raise HardwareError(
            f"at rest the IMU reads roll {roll:+.2f} rad, pitch {pitch:+.2f} rad, beyond the {max_tilt} rad "
            "fall limit: lay the robot level, or tell --mount how the IMU is mounted"
        )


def _row(tick: Tick, start: float, phase: int, reading: ImuReading, contacts: np.ndarray | None) -> dict[str, Any]:
    return {
        "time": tick.deadline - start,
        "phase": phase,
        "raw": reading.raw,
        "gyro": reading.gyro,
        "accel": reading.accel,
        "attitude": np.array([reading.roll, reading.pitch]),
        "contacts": np.full(4, np.nan) if contacts is None else contacts,
        "period": tick.period,
        "command": np.full(3, np.nan),
        "asked": np.full(3, np.nan),
        "source": "",
    }


class _Robot:
    """One run's state: the phase, the last command sent, why it is ending."""

    def __init__(
        self,
        controller: Controller,
        pca: Pca9685,
        options: RunOptions,
        result: RunResult,
        source: CommandSource | None = None,
    ) -> None:
        self.controller, self.pca, self.options, self.result = controller, pca, options, result
        self.source = source
        self.limiter = CommandLimiter(CommandLimits.of(controller), controller.control_dt) if source else None
        self.asked = Command()
        """What the source asked at this tick (before the limits)."""
        self.stopping = ""
        """Why the steered walk is ramping down to a stop ("" while it is not)."""
        self.still = 0
        self.still_steps = int(round(controller.gait.config.period / controller.control_dt))
        """Ticks the robot stands at the zero command before it sits down: one gait period."""
        self.stand_steps = int(round(options.stand_seconds / controller.control_dt))
        self.dt = controller.control_dt
        self.rest = poses.rest_pose()
        self.stand = controller.reset()
        self.phase, self.phase_step = STAND, 0
        self.sit_from = self.rest
        self.sent = self.rest
        self.pulses = controller.pulse_widths(self.rest)
        self.walk_limit = None if options.seconds is None else int(round(options.seconds / self.dt))
        self.channels = [int(channel) for channel in controller.calibration.channels]
        self.silences = [Silence() for _ in self.channels]
        self.board_silent = False
        """A channel has been silent for MAX_SILENCE_S: the run ends at once."""

    def send(self, q: np.ndarray, due: float, now: float) -> bool:
        """Write q's pulses for the tick due at `due`; False when some channel's write failed (it
        keeps its last pulse: `pulses` and `sent` say what the chip has). A channel silent for
        MAX_SILENCE_S sets `board_silent` and the reason."""
        pulses = self.controller.pulse_widths(q)
        try:
            self.pca.write(pulses, self.channels)
        except OSError as exc:  # FrameError: the other channels were written
            kept = np.isin(self.channels, getattr(exc, "channels", self.channels))
            self.pulses, self.sent = np.where(kept, self.pulses, pulses), np.where(kept, self.sent, q)
            self.result.write_misses += 1
            silent = []
            for channel, failed, silence in zip(self.channels, kept, self.silences):
                if not failed:
                    silence.through()
                elif silence.failed(due, now):
                    silent.append(channel)
            if silent:
                which = "stopped answering" if kept.all() else f"failed channels {silent}"
                text = (
                    f"the PCA9685 at 0x{self.options.pca_address:02x} {which} ({exc.strerror or exc}) "
                    f"for {max(s.lasted(now) for s in self.silences):.2f} s: no sit-down possible"
                )
                self.result.reason = f"{self.result.reason}; {text}" if self.result.reason else text
                self.result.outage = self.board_silent = True
            return False
        for s in self.silences:
            s.through()
        self.pulses, self.sent = pulses, q
        return True

    def stop(self, reason: str, fell: bool = False) -> None:
        """Sit down now."""
        self.result.reason, self.result.fell = reason, fell
        self.phase, self.phase_step, self.sit_from = SIT, 0, self.sent

    def request_stop(self, reason: str) -> None:
        """End the run for `reason`: a steered walk ramps its command to zero and stands first;
        otherwise it sits down now. Nothing changes for a stop already under way."""
        if self.phase == SIT or self.stopping:
            return
        if self.phase == WALK and self.limiter is not None:
            self.stopping = reason
        else:
            self.stop(reason)

    def command(self, reading: ImuReading, contacts: np.ndarray | None, row: dict[str, Any]) -> np.ndarray | None:
        """This tick's joint targets, or None when the sit-down is over."""
        o, c = self.options, self.controller
        if self.phase in (STAND, WALK):
            worst = max(abs(reading.roll), abs(reading.pitch))
            if worst > o.max_tilt:
                axis = "roll" if abs(reading.roll) >= abs(reading.pitch) else "pitch"
                value = reading.roll if axis == "roll" else reading.pitch
                fell = f"fell: {axis} {value:+.2f} rad, beyond the training's termination tilt {o.max_tilt} rad"
                self.stop(f"{self.stopping}; then {fell}" if self.stopping else fell, True)
            elif self.walk_limit is not None and self.result.walk_steps >= self.walk_limit:
                self.request_stop(f"walked the {o.seconds:g} s asked for")
        if self.phase == STAND:
            steps = int(round(o.stand_seconds / self.dt))
            if self.phase_step < steps:
                self.phase_step += 1
                return poses.blend(self.rest, self.stand, self.phase_step / steps)
            self.phase = WALK
            c.reset()
        if self.phase == WALK and self.stopping and self.still >= self.still_steps:
            self.stop(self.stopping)
        if self.phase == WALK:
            if self.limiter is not None and self.source is not None:
                command = self.limiter.step(Command() if self.stopping else self.asked)
                c.set_command(command)
                self.still += bool(self.stopping) and command.is_zero()
                row.update(command=np.array(command), source="stop" if self.stopping else self.source.name)
            readings = {"imu": reading.values()}
            if contacts is not None and "contacts" in sensor_segments(c):
                readings["contacts"] = contacts
            obs = c.observation(**readings)
            q = c.step(obs)
            row.update(obs=obs, action=c.last_action.copy())
            self.result.walk_steps += 1
            return q
        steps = int(round(o.sit_seconds / self.dt))
        if self.phase_step >= steps:
            return None
        self.phase_step += 1
        return poses.blend(self.sit_from, self.rest, self.phase_step / steps)


def run(
    bus: I2CBus,
    controller: Controller,
    options: RunOptions,
    clock: Clock,
    feet: Feet | None = None,
    log: StepLog | None = None,
    output_enable: OutputEnable | None = None,
    source: CommandSource | None = None,
) -> RunResult:
    """Stand up, walk, sit down, release (module docstring). Hardware faults found before any
    servo moved raise HardwareError; once the servos are driven, the run ends released.
    `output_enable` is the board's OE pin where it is wired: held high until the chip runs.
    `source` gives a steering export its commands (spotbench.deploy.operator); it is closed when
    the run ends, however it ends."""
    try:
        check_feet(controller, feet is not None)
        source = check_source(controller, source)
    except BaseException:
        if source is not None:
            source.close()
        raise
    result = RunResult("", log=log if log is not None else StepLog())
    if source is not None:
        result.command_source = source.name
        result.log.meta.update(
            command_source=source.name,
            command_ranges=np.array(CommandLimits.of(controller).ranges),
            command_accel=np.array(CommandLimits.of(controller).accel),
        )
    try:
        _run(bus, controller, options, clock, feet, output_enable, source, result)
    finally:
        if source is not None:
            source.close()
    return result


def _run(
    bus: I2CBus,
    controller: Controller,
    options: RunOptions,
    clock: Clock,
    feet: Feet | None,
    output_enable: OutputEnable | None,
    source: CommandSource | None,
    result: RunResult,
) -> None:
    where = "" if options.bus_number is None else f" on I2C bus {options.bus_number}"
    retrying = RetryingBus(bus)
    pca = Pca9685(retrying, options.pca_address)
    pca.check(where)
    imu = _start_imu(retrying, options, clock, controller.control_dt)
    result.chip = imu.chip.chip
    signals = StopSignals()
    robot = _Robot(controller, pca, options, result, source)
    with signals.installed():
        try:
            _check_level(*imu.calibrate(clock), options.max_tilt)
            result.log.meta.update(
                control_dt=controller.control_dt, gyro_bias=imu.gyro_bias, chip=result.chip, **_level_meta(options)
            )
            result.released = True  # from here on the servos are driven, and released at the end
            pca.start(sleep=lambda s: sleep_for(clock, s))
            if output_enable is not None:
                output_enable.enable()
            _loop(robot, imu, feet, clock, signals)
        except BaseException as exc:  # Ctrl-C outside the main thread, a chip that stopped answering
            result.reason = result.reason or f"{type(exc).__name__}: {exc}"
            raise
        finally:
            if result.released:
                _release(pca, output_enable, clock, result)
            if source is not None:
                source.close()
            result.retries = retrying.retries
            if robot.limiter is not None:
                result.clipped = robot.limiter.clipped
                result.log.meta.update(clipped_commands=result.clipped)
            result.log.meta.update(
                reason=result.reason,
                release=result.release,
                release_error=result.release_error,
                oe_error=result.oe_error,
                retries=result.retries,
                imu_misses=result.imu_misses,
                write_misses=result.write_misses,
            )
            result.log.save()


def _release(pca: Pca9685, output_enable: OutputEnable | None, clock: Clock, result: RunResult) -> None:
    """OE high where it is wired (it needs no I2C), then the full-off write, tried
    RELEASE_ATTEMPTS times RELEASE_INTERVAL_S apart; how it went goes into `result`. Nothing is
    raised, so that the log is saved and an exception on its way out is not replaced."""
    if output_enable is not None:
        try:
            output_enable.disable()
        except Exception as exc:  # gpiod's own errors too: the full-off write must still be tried
            result.oe_error = f"{type(exc).__name__}: {exc}"
    for attempt in range(1, RELEASE_ATTEMPTS + 1):
        try:
            pca.release()
            break
        except OSError as exc:
            if attempt == RELEASE_ATTEMPTS:
                result.release_error = f"full-off: {exc.strerror or exc}, {RELEASE_ATTEMPTS} tries"
                if output_enable is not None and not result.oe_error:
                    result.release_error += "; OE is high, but only until this command exits"
                return
            sleep_for(clock, RELEASE_INTERVAL_S)
    result.release = "full-off" if output_enable is None or result.oe_error else "full-off, OE high"


class _HeldImu:
    """The calibrated IMU as the loop reads it: a failed read holds the last reading (at first,
    the calibration's at rest) until the IMU has been silent for MAX_SILENCE_S; then `silent`
    says why the walk must stop, and it is read no more (a hanging bus would cost each tick its
    timeout). Each read moves the filter on by the time since the last good one (the ticks that
    failed or that the schedule skipped)."""

    def __init__(self, imu: BodyImu, clock: Clock, result: RunResult) -> None:
        assert imu.rest is not None, "the IMU is read only after its calibration"
        self.imu, self.clock, self.result = imu, clock, result
        self.last: ImuReading = imu.rest
        self.last_due: float | None = None
        """When the last good read was due (None before the first: the filter's own step)."""
        self.silence = Silence()
        self.silent = ""

    def read(self, due: float) -> tuple[ImuReading, bool]:
        """The reading of the tick due at `due`, and whether it is the last one held."""
        if self.silent:
            return self.last, True
        try:
            gap = None if self.last_due is None else due - self.last_due
            self.last = self.imu.read(gap if gap is not None and gap > 1.5 * self.imu.filter.dt else None)
        except HardwareError as exc:
            self.result.imu_misses += 1
            now = self.clock.now()
            if self.silence.failed(due, now):
                self.silent = f"{exc} for {self.silence.lasted(now):.2f} s"
                self.result.outage = True
            return self.last, True
        self.last_due = due
        self.silence.through()
        return self.last, False


def _on_signals(robot: _Robot, names: list[str]) -> bool:
    """Act on the signals received since the last tick; True: release at once."""
    result = robot.result
    for name in names:
        text = _describe_signal(name)
        if robot.phase != SIT and not robot.stopping:
            robot.request_stop(f"{text} during the {'stand-up' if robot.phase == STAND else 'walk'}")
        elif name not in ESCALATING:
            continue  # the same hangup again
        elif robot.phase == SIT:
            result.reason += f"; {text} during the sit-down: released at once"
            return True
        else:
            robot.stop(f"{robot.stopping}; {text} during the stop: sat down at once")
    return False


def _loop(robot: _Robot, imu: BodyImu, feet: Feet | None, clock: Clock, signals: StopSignals) -> None:
    result, controller = robot.result, robot.controller
    schedule = Schedule(clock, controller.control_dt)
    walk_start = schedule.start + robot.stand_steps * controller.control_dt
    seen = 0
    sensors = _HeldImu(imu, clock, result)
    while True:
        tick = schedule.wait()
        was_silent = bool(sensors.silent)
        reading, imu_held = sensors.read(tick.deadline)
        contacts = feet.read() if feet is not None else None
        if sensors.silent and not was_silent:
            if robot.phase == SIT:
                result.reason += f"; {sensors.silent} during the sit-down"
            else:
                robot.stop(sensors.silent)
        if len(signals.received) > seen:
            new, seen = signals.received[seen:], len(signals.received)
            if _on_signals(robot, new):
                break
        row = _row(tick, schedule.start, robot.phase, reading, contacts)
        row.update(obs=np.full(controller.observation_dim, np.nan), action=np.full(14, np.nan), imu_held=imu_held)
        if robot.source is not None and robot.phase != SIT:
            robot.asked = robot.source.poll(tick.deadline - walk_start)
            row["asked"] = np.array(robot.asked)
            if robot.source.stopped:
                robot.request_stop(robot.source.stopped)
        q = robot.command(reading, contacts, row)
        if q is None:
            break
        row["phase"] = robot.phase
        row.update(compute=clock.now() - tick.woke, lateness=clock.now() - tick.deadline)
        held = schedule.late(tick)
        write_failed = False if held else not robot.send(q, tick.deadline, clock.now())
        schedule.finish(tick)
        row.update(targets=q, pulses=robot.pulses, held=held, write_failed=write_failed, busy=clock.now() - tick.woke)
        result.log.append(**row)
        result.steps += 1
        result.overruns, result.held, result.missed = schedule.overruns, schedule.held, schedule.missed
        if robot.board_silent:
            break
    result.log.meta.update(overruns=schedule.overruns, missed=schedule.missed)


def dry_run(
    bus: I2CBus,
    controller: Controller,
    options: RunOptions,
    clock: Clock,
    report: Callable[[str], None],
    feet: Feet | None = None,
    log: StepLog | None = None,
    source: CommandSource | None = None,
) -> RunResult:
    """The sensors, read and printed at the control rate's schedule, no servo driven: the
    PCA9685 is only looked for. Ends after --seconds, at a signal, or when the IMU has been
    silent for MAX_SILENCE_S (a read failing twice before that holds the last reading). With a
    command `source` (a gamepad, a keyboard), each line also shows the command it asks for after
    the limits, which is how a gamepad's mapping is checked with no servo moving; the operator
    gone, or its stop, ends it too."""
    try:
        source = check_source(controller, source) if source is not None else None
        return _dry_run(bus, controller, options, clock, report, feet, log, source)
    finally:
        if source is not None:
            source.close()


def _dry_run(
    bus: I2CBus,
    controller: Controller,
    options: RunOptions,
    clock: Clock,
    report: Callable[[str], None],
    feet: Feet | None,
    log: StepLog | None,
    source: CommandSource | None,
) -> RunResult:
    result = RunResult("", log=log if log is not None else StepLog())
    limiter = CommandLimiter(CommandLimits.of(controller), controller.control_dt) if source is not None else None
    if source is not None:
        result.command_source = source.name
        result.log.meta.update(command_source=source.name)
    where = "" if options.bus_number is None else f" on I2C bus {options.bus_number}"
    retrying = RetryingBus(bus)
    Pca9685(retrying, options.pca_address).check(where)
    imu = _start_imu(retrying, options, clock, controller.control_dt)
    result.chip = imu.chip.chip
    signals = StopSignals()
    every = max(1, int(round(DRY_RUN_PRINT_S / controller.control_dt)))
    with signals.installed():
        try:
            roll, pitch = imu.calibrate(clock)
            bias = ", ".join(f"{b:+.4f}" for b in imu.gyro_bias)
            report(
                f"{result.chip} at 0x{options.imu_address:02x}; gyro offset ({bias}) rad/s; at rest roll "
                f"{roll:+.3f} pitch {pitch:+.3f} rad; PCA9685 found at 0x{options.pca_address:02x} (not driven); "
                + _level_text(options)
            )
            result.log.meta.update(control_dt=controller.control_dt, gyro_bias=imu.gyro_bias, **_level_meta(options))
            schedule = Schedule(clock, controller.control_dt)
            sensors = _HeldImu(imu, clock, result)
            limit = None if options.seconds is None else int(round(options.seconds / controller.control_dt))
            stopped = ""
            while not (signals.received or sensors.silent or stopped) and (limit is None or result.steps < limit):
                tick = schedule.wait()
                reading, imu_held = sensors.read(tick.deadline)
                contacts = feet.read() if feet is not None else None
                row = _row(tick, schedule.start, DRY_RUN, reading, contacts)
                command_text = ""
                if source is not None and limiter is not None:
                    asked = source.poll(tick.deadline - schedule.start)
                    command = limiter.step(asked)
                    stopped = source.stopped
                    row.update(asked=np.array(asked), command=np.array(command), source=source.name)
                    command_text = "  command " + " ".join(f"{v:+.2f}" for v in command)
                row.update(compute=clock.now() - tick.woke, imu_held=imu_held)
                schedule.finish(tick)
                row["busy"] = clock.now() - tick.woke
                result.log.append(**row)
                if result.steps % every == 0:
                    feet_text = "" if contacts is None else " feet " + "".join(str(int(v)) for v in contacts)
                    report(
                        f"t {row['time']:6.2f} s  roll {reading.roll:+.3f} pitch {reading.pitch:+.3f} rad  gyro "
                        + " ".join(f"{v:+.3f}" for v in reading.gyro)
                        + " rad/s  accel "
                        + " ".join(f"{v:+.2f}" for v in reading.accel)
                        + f" m/s^2{feet_text}{command_text}"
                        + (" (this read failed: the last reading held)" if imu_held else "")
                    )
                result.steps += 1
            result.overruns, result.missed = schedule.overruns, schedule.missed
            if signals.received:
                result.reason = _describe_signal(signals.received[0])
            else:
                result.reason = sensors.silent or stopped or f"read for {options.seconds:g} s"
        finally:
            result.retries = retrying.retries
            result.log.meta.update(reason=result.reason, retries=result.retries, imu_misses=result.imu_misses)
            result.log.save()
    return result
