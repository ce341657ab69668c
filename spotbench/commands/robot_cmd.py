"""`spotbench export`, `spotbench deploy-check` and `spotbench robot run|level|replay|sim`: the robot
side's commands. Registration only; the work (which loads torch, Stable-Baselines3 and PyBullet,
or smbus2 on the robot) is imported when a command runs, so that `spotbench --help` stays light."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from spotbench.commands.options import chance, positive_float, positive_int
from spotbench.commands.options import seed as seed_number

if TYPE_CHECKING:
    from spotbench.deploy.controller import Controller
    from spotbench.deploy.operator import CommandSource


def register_export(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="write a finished run's policy for the robot: arrays and JSON, no pickles (spotbench.deploy)"
    )
    p.add_argument("run_dir", type=Path, help="a finished training run directory")
    p.add_argument("--out", type=Path, required=True, help="export directory to create")
    p.add_argument("--force", action="store_true", help="replace an existing export directory")
    p.set_defaults(func=_export)


def register_deploy_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "deploy-check",
        help="run an exported controller in the simulator, sensors in and joint targets out, beside the original run",
    )
    p.add_argument("export_dir", type=Path, help="an export directory (spotbench export)")
    p.add_argument("--episodes", type=positive_int, default=3, help="randomized episodes on the evaluation seeds")
    p.add_argument("--run", type=Path, help="the original run directory (default: the one recorded in the export)")
    p.set_defaults(func=_deploy_check)


def _export(args: argparse.Namespace) -> int:
    from spotbench.deploy.bundle import kept_on_replace
    from spotbench.train.export import export_run

    kept = kept_on_replace(args.out) if args.force else []
    out = export_run(args.run_dir, args.out, force=args.force)
    if kept:
        calibration = f"{' and '.join(kept)} kept from the export it replaced (the robot's calibration)"
    else:
        calibration = "servos.json (DS3218 default: calibrate it for your robot, see docs/robot.md)"
    print(f"exported {args.run_dir} -> {out}: controller.json, arrays.npz, {calibration}")
    return 0


def _deploy_check(args: argparse.Namespace) -> int:
    from spotbench.commands.deploy_check import deploy_check

    r = deploy_check(args.export_dir, args.episodes, args.run)
    print(
        f"deploy-check {args.export_dir} against {r['run']} "
        f"({r['scenario']}, {len(r['seeds'])} randomized episodes of up to {r['horizon']} steps)"
    )
    print(
        f"{'seed':>8} {'return export':>14} {'return run':>11} {'distance export':>16} "
        f"{'distance run':>13} {'same until step':>16}"
    )
    for seed, e, o in zip(r["seeds"], r["export"], r["original"]):
        print(
            f"{seed:>8} {e['return']:14.4f} {o['return']:11.4f} {e['distance']:16.4f} {o['distance']:13.4f} "
            f"{'end' if e['parts_at'] is None else e['parts_at']:>16}"
        )
    print(
        f"{'mean':>8} {r['return_mean'][0]:14.4f} {r['return_mean'][1]:11.4f} "
        f"{r['distance_mean'][0]:16.4f} {r['distance_mean'][1]:13.4f}"
    )
    print(
        f"per step over {r['steps']} steps: max |action export - action run| = {r['max_action_error']:.2g}, "
        f"max |joint target - simulator's| = {r['max_target_error']:.2g} rad"
    )
    print("agree" if r["agree"] else f"DISAGREE: {r['reason']}")
    return 0 if r["agree"] else 1


# --- on the robot: robot run / level / replay / sim -------------------------------------------
def _i2c_address(text: str) -> int:
    from spotbench.deploy.i2c import address

    try:
        return address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _hardware_number(what: str) -> Callable[[str], int]:
    """An option's type: a whole number, 0 or more, naming a piece of hardware; else "'TEXT' is
    not WHAT"."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = -1
        if value < 0:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
        return value

    return parse


_bus_number = _hardware_number("an I2C bus number (the N of /dev/i2c-N)")
_gpio_line = _hardware_number("a GPIO line (its BCM number, e.g. 4)")


MOUNT_HELP = (
    "the body axes the IMU chip's X, Y, Z arrows point along (x forward, y left, z up), e.g. x,-y,-z "
    "for a chip mounted upside down (docs/robot.md)"
)


def _mount_option(p: argparse.ArgumentParser, recorded: bool = False) -> None:
    """--mount (default x,y,z; for robot run, the one imu.json records if the export has one) and --max-tilt."""
    if recorded:
        p.add_argument("--mount", help=MOUNT_HELP + "; default: the one EXPORT_DIR/imu.json records, else x,y,z")
    else:
        p.add_argument("--mount", default="x,y,z", help=MOUNT_HELP)
    p.add_argument(
        "--max-tilt",
        type=positive_float,
        metavar="RAD",
        help="fall limit for an export that does not record the training's termination tilt (or a stricter one)",
    )


def _command_options(p: argparse.ArgumentParser) -> None:
    """Where a steering export's commands come from (spotbench.deploy.operator): one of a fixed
    command, a timed sequence, a gamepad, a keyboard; with the gamepad's mapping."""
    sources = p.add_mutually_exclusive_group()
    sources.add_argument(
        "--command", metavar="VX,VY,WZ", help="a steering export: walk this one command (m/s, m/s, rad/s), e.g. 0.2,0,0"
    )
    sources.add_argument(
        "--commands",
        metavar="'VX,VY,WZ@T ...'",
        help="a steering export: a timed sequence, each held from T s of the walk on, "
        "e.g. '0.2,0,0@0 0,0,0.6@4 0,0,0@8'",
    )
    sources.add_argument(
        "--gamepad",
        metavar="PATH",
        help="a steering export: drive it with a gamepad, /dev/input/jsN (or a FIFO or pty carrying joystick events)",
    )
    sources.add_argument(
        "--keyboard",
        action="store_true",
        help="a steering export: drive it from this terminal's keys (over SSH too): w/s, a/d, q/e, space stops, "
        "x quits",
    )
    p.add_argument(
        "--axes",
        metavar="VX,VY,WZ",
        help="with --gamepad: the joystick axis of each command, '-' inverts it (default: -1,-0,-3, left stick "
        "forward and sideways, right stick turns)",
    )
    p.add_argument(
        "--stop-button",
        type=_hardware_number("a joystick button number (0 or more)"),
        metavar="N",
        help="with --gamepad: the button that sits the robot down and ends the run (default: 1, B or Circle)",
    )


def _command_source(args: argparse.Namespace, controller: Controller) -> CommandSource | None:
    """The source the options ask for, opened and checked (a one-line UsageError before any
    servo moves: a gamepad missing or not a joystick, a source for an export that takes no
    command, a steering export without one, a command outside the trained ranges)."""
    from spotbench.deploy import operator
    from spotbench.errors import UsageError
    from spotbench.gait.command import parse_command, parse_command_sequence

    given = [
        name
        for name, value in (
            ("--command", args.command),
            ("--commands", args.commands),
            ("--gamepad", args.gamepad),
            ("--keyboard", args.keyboard or None),
        )
        if value is not None
    ]
    for option, value in (("--axes", args.axes), ("--stop-button", args.stop_button)):
        if value is not None and args.gamepad is None:
            raise UsageError(f"{option} maps a gamepad's controls: it needs --gamepad")
    if not controller.takes_command:
        if given:
            raise UsageError(
                f"{given[0]}: {args.export_dir} was trained without commands and takes none "
                "(a steering export comes from a *-steer scenario)"
            )
        return None
    if not given:
        if getattr(args, "dry_run", False):
            return None  # the sensors only
        raise UsageError(
            f"{args.export_dir} steers by a velocity command: give --command VX,VY,WZ, --commands, "
            "--gamepad PATH or --keyboard"
        )
    ranges = operator.CommandLimits.of(controller).ranges
    try:
        if args.command is not None:
            return operator.FixedCommand(parse_command(args.command), ranges)
        if args.commands is not None:
            return operator.TimedCommands(parse_command_sequence(args.commands), ranges)
    except ValueError as exc:
        raise UsageError(f"{given[0]}: {exc}") from None
    if args.gamepad is not None:
        axes = operator.parse_axes(args.axes or operator.DEFAULT_AXES)
        stop = operator.DEFAULT_STOP_BUTTON if args.stop_button is None else args.stop_button
        return operator.Gamepad.open(args.gamepad, ranges, axes, stop)
    keyboard = operator.Keyboard(sys.stdin.fileno(), ranges)
    print(operator.KEYBOARD_HELP)
    return keyboard


def register_robot(sub: argparse._SubParsersAction) -> None:
    robot = sub.add_parser("robot", help="on the robot: run an export on the SpotMicro, replay its log, or rehearse it")
    verbs = robot.add_subparsers(dest="robot_command", required=True, metavar="ACTION")

    run = verbs.add_parser(
        "run",
        help="stand up, walk the policy at its control rate, sit down, release (Raspberry Pi, PCA9685, MPU-6050)",
    )
    run.add_argument("export_dir", type=Path, help="an export directory (spotbench export), calibrated servos.json")
    run.add_argument("--bus", type=_bus_number, default=1, help="I2C bus number (/dev/i2c-N)")
    run.add_argument("--pca-address", type=_i2c_address, default=0x40, help="PCA9685 address")
    run.add_argument("--imu", choices=("mpu6050",), default="mpu6050", help="IMU chip family (MPU-6050/6500/9250)")
    run.add_argument("--imu-address", type=_i2c_address, default=0x68, help="IMU address (0x69 with AD0 high)")
    run.add_argument("--seconds", type=positive_float, help="walking time (default: until Ctrl-C or a fall)")
    run.add_argument("--log", type=Path, metavar="PATH", help="write every step to this .npz file")
    run.add_argument("--dry-run", action="store_true", help="read and print the sensors; drive no servo")
    run.add_argument("--feet", metavar="GPIO,GPIO,GPIO,GPIO", help="BCM GPIO lines of the FL, FR, BL, BR foot switches")
    run.add_argument(
        "--oe-pin",
        type=_gpio_line,
        metavar="GPIO",
        help="BCM GPIO line wired to the PCA9685's OE pin: raised at the release, which then needs no I2C",
    )
    _command_options(run)
    _mount_option(run, recorded=True)
    run.set_defaults(func=_robot_run)

    calibrate = verbs.add_parser(
        "calibrate",
        help="measure each joint's servo (channel, centre, scale and direction, limits) into EXPORT_DIR/servos.json, "
        "moving it from the keyboard; each joint is saved as it is finished",
    )
    calibrate.add_argument("export_dir", type=Path, help="the export directory robot run runs (servos.json is there)")
    calibrate.add_argument("--joint", nargs="+", metavar="NAME", help="only these joints, e.g. FL_hip (default: all)")
    calibrate.add_argument("--bus", type=_bus_number, default=1, help="I2C bus number (/dev/i2c-N)")
    calibrate.add_argument("--pca-address", type=_i2c_address, default=0x40, help="PCA9685 address")
    calibrate.set_defaults(func=_robot_calibrate)

    level = verbs.add_parser(
        "level",
        help="with the robot at rest and its body level: measure the IMU's tilt (accelerometer offset, a chip "
        "mounted off) and write EXPORT_DIR/imu.json, which robot run then corrects by; drives no servo",
    )
    level.add_argument("export_dir", type=Path, help="the export directory robot run runs (imu.json goes there)")
    level.add_argument("--bus", type=_bus_number, default=1, help="I2C bus number (/dev/i2c-N)")
    level.add_argument("--imu-address", type=_i2c_address, default=0x68, help="IMU address (0x69 with AD0 high)")
    level.add_argument("--mount", default="x,y,z", help=MOUNT_HELP + "; recorded in imu.json for robot run")
    level.add_argument("--seconds", type=positive_float, help="averaging time at rest, at least 0.5 s (default: 2 s)")
    level.set_defaults(func=_robot_level)

    replay = verbs.add_parser(
        "replay", help="check that the export reproduces a run's logged actions from its logged observations"
    )
    replay.add_argument("log", type=Path, help="a log written by robot run --log")
    replay.add_argument("export_dir", type=Path, help="the export the robot ran")
    replay.set_defaults(func=_robot_replay)

    sim = verbs.add_parser(
        "sim",
        help="rehearsal: the unchanged robot run loop on the simulated robot, through emulated I2C chips",
    )
    sim.add_argument("export_dir", type=Path, help="an export directory (spotbench export)")
    sim.add_argument("--seconds", type=positive_float, default=10.0, help="walking time")
    sim.add_argument("--seed", type=seed_number, default=0, help="terrain, physics draw and sensor noise")
    sim.add_argument("--gui", action="store_true", help="show it in PyBullet's window, in real time (needs a display)")
    sim.add_argument("--log", type=Path, metavar="PATH", help="write every step to this .npz file, as robot run does")
    sim.add_argument(
        "--tip-over-at",
        type=positive_float,
        metavar="S",
        help="tip the robot over S seconds after the start (calibration 1 s, stand-up 2 s), to see it sit down",
    )
    sim.add_argument(
        "--i2c-errors",
        type=chance,
        default=0.0,
        metavar="P",
        help="make each IMU read and servo write fail with chance P (errno 121), as on a noisy bus, to see the "
        "loop ride the failures out (default: 0)",
    )
    _command_options(sim)
    _mount_option(sim)
    sim.set_defaults(func=_robot_sim)


def _robot_run(args: argparse.Namespace) -> int:
    from spotbench.deploy import runtime
    from spotbench.deploy.clock import MonotonicClock
    from spotbench.deploy.controller import Controller
    from spotbench.deploy.feet import GpioFeet, parse_lines
    from spotbench.deploy.i2c import open_bus
    from spotbench.deploy.level import resolve_mount
    from spotbench.deploy.output_enable import GpioOutputEnable
    from spotbench.deploy.steplog import StepLog
    from spotbench.errors import UsageError

    controller = Controller.load(args.export_dir)
    mount, level = resolve_mount(args.export_dir, args.mount)  # imu.json checked before any hardware is touched
    options = runtime.RunOptions(
        max_tilt=runtime.termination_tilt(controller, args.max_tilt, args.export_dir),
        seconds=args.seconds,
        pca_address=args.pca_address,
        imu_address=args.imu_address,
        bus_number=args.bus,
        mount=mount,
        level=None if level is None else level.rotation,
    )
    feet_lines = parse_lines(args.feet) if args.feet else None
    if args.oe_pin is not None and args.oe_pin in (feet_lines or []):
        raise UsageError(f"--oe-pin {args.oe_pin} is one of the --feet lines")
    if not args.dry_run:
        runtime.check_feet(controller, feet_lines is not None)  # before any hardware is touched
    source = _command_source(args, controller)  # refused or opened before any hardware is touched
    try:
        bus = open_bus(args.bus)
        feet = GpioFeet(feet_lines) if feet_lines is not None else None
        output_enable = GpioOutputEnable(args.oe_pin) if args.oe_pin is not None else None  # claimed high
        log = StepLog(args.log)
        if args.dry_run:
            result = runtime.dry_run(bus, controller, options, MonotonicClock(), print, feet, log, source)
            print(
                f"dry run stopped: {result.reason}; {result.steps} readings ({result.retries} retried, "
                f"{result.imu_misses} failed twice: the last held), "
                f"{result.overruns} overruns; no servo driven"
            )
            return 1 if result.failed else 0
        result = runtime.run(bus, controller, options, MonotonicClock(), feet, log, output_enable, source)
    finally:
        if source is not None:
            source.close()  # the terminal's mode restored, whatever happened
    _say(result.summary())
    return 1 if result.failed else 0


def _say(line: str) -> None:
    """The last line, unless the terminal has gone with the operator (the --log keeps it)."""
    try:
        print(line, flush=True)
    except OSError:
        pass


def _robot_level(args: argparse.Namespace) -> int:
    from spotbench.deploy import level
    from spotbench.deploy.clock import MonotonicClock
    from spotbench.deploy.i2c import open_bus
    from spotbench.deploy.mounting import parse_mount

    seconds = level.check_seconds(level.LEVEL_SECONDS if args.seconds is None else args.seconds)
    level.check_export_dir(args.export_dir)
    parse_mount(args.mount)  # a bad --mount before the bus is opened
    bus = open_bus(args.bus)
    measured, path = level.calibrate(
        bus, MonotonicClock(), args.export_dir, args.mount, seconds, args.imu_address, args.bus
    )
    print(measured.summary(path))
    return 0


def _robot_calibrate(args: argparse.Namespace) -> int:
    from spotbench.deploy.bundle import CALIBRATION_FILE
    from spotbench.deploy.calibration import Calibration
    from spotbench.deploy.i2c import open_bus
    from spotbench.deploy.pca9685 import Pca9685
    from spotbench.deploy.servo_setup import calibrate_servos, parse_joints

    joints = parse_joints(args.joint)
    Calibration.load(args.export_dir / CALIBRATION_FILE)  # missing or corrupt: refused before the bus opens
    pca = Pca9685(open_bus(args.bus), args.pca_address)
    pca.check(f" on I2C bus {args.bus}")
    pca.start()
    saved = calibrate_servos(pca, args.export_dir, joints)
    print(f"{len(saved)} of {len(joints)} joints calibrated into {args.export_dir / CALIBRATION_FILE}; servos released")
    return 0 if len(saved) == len(joints) else 1


def _robot_replay(args: argparse.Namespace) -> int:
    from spotbench.deploy.controller import Controller
    from spotbench.deploy.steplog import REPLAY_TOLERANCE, describe, read_log, replay

    log = read_log(args.log)
    print(describe(log))
    r = replay(log, Controller.load(args.export_dir))
    print(
        f"replayed {r.steps} walking steps: max |action - logged| {r.max_action_error:.2g}, max |joint target - "
        f"logged| {r.max_target_error:.2g} rad, max |observation - logged| {r.max_phase_error:.2g}"
    )
    print("reproduced" if r.agrees else f"DIFFERENT (tolerance {REPLAY_TOLERANCE}): not the export that ran")
    return 0 if r.agrees else 1


def _robot_sim(args: argparse.Namespace) -> int:
    import numpy as np

    from spotbench.deploy.controller import Controller
    from spotbench.deploy.mounting import parse_mount
    from spotbench.deploy.runtime import termination_tilt
    from spotbench.deploy.steplog import WALK
    from spotbench.evaluate.rehearsal import TIP_OVER_RAD, BusFaults, rehearse

    controller = Controller.load(args.export_dir)
    mount = parse_mount(args.mount)
    max_tilt = termination_tilt(controller, args.max_tilt, args.export_dir)
    r = rehearse(
        controller,
        seed=args.seed,
        seconds=args.seconds,
        gui=args.gui,
        log_path=args.log,
        mount=mount,
        tip_over=None if args.tip_over_at is None else (args.tip_over_at, TIP_OVER_RAD),
        max_tilt=max_tilt,
        faults=BusFaults(args.i2c_errors, seed=args.seed),
        source=_command_source(args, controller),
    )
    walk = r.result.log.column("phase") == WALK if r.result.log.rows else np.zeros(0, dtype=bool)
    error = np.sqrt(np.nanmean(r.attitude_error[walk] ** 2, axis=0)) if walk.any() else np.zeros(2)
    forward, left, turned = r.walked()
    steered = f" (body axes: {forward:+.2f} m forward, {left:+.2f} m left, turned {turned:+.2f} rad)"
    _say(
        f"rehearsal (simulated time, emulated PCA9685 and MPU-6050): walked {r.distance:.2f} m"
        f"{steered if controller.takes_command else ''}; "
        f"{'fell' if r.fell else 'did not fall'}; attitude filter vs simulator while walking: RMS roll "
        f"{error[0]:.4f}, pitch {error[1]:.4f} rad"
    )
    _say(r.result.summary())
    return 1 if r.result.failed else 0
