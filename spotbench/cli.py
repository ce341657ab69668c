"""The `spotbench` command: one entry point, with a subcommand per job.

Errors a user can cause (a bad flag or value, a missing or corrupt file, an existing run) end
with one line on stderr naming what is wrong and exit status 2; nothing already written is lost.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from spotbench import __version__, interrupt
from spotbench.commands.options import HelpFormatter, positive_float, positive_int, seed, step_count
from spotbench.errors import UsageError
from spotbench.scenarios import TERRAINS
from spotbench.sim.config import DEFAULT_ENGINE, ENGINES

EXTRAS = {
    **dict.fromkeys(("pybullet", "mujoco", "gymnasium", "matplotlib", "scipy", "imageio", "tqdm"), "sim"),
    **dict.fromkeys(("torch", "stable_baselines3", "sb3_contrib"), "train"),
    "ray": "ray",
    "smbus2": "robot",
}
"""The extra (pyproject.toml) that installs each package a command may miss; the package itself
needs numpy only, which is all the robot side imports."""
TRAINING_COMMANDS = ("train", "evaluate", "study", "export", "deploy-check")
"""Commands that load or train Stable-Baselines3 models: without the simulator they need [train],
which brings it."""


def missing_extra(exc: ModuleNotFoundError, command: str | None) -> str | None:
    """The one-line error for a command run without the extra it needs (None: not ours)."""
    package = (exc.name or "").split(".")[0]
    extra = EXTRAS.get(package)
    if extra is None:
        return None
    if extra == "sim" and command in TRAINING_COMMANDS:
        extra = "train"
    what = {
        "sim": "the simulator, plots and statistics",
        "train": "the simulator and the training stack",
        "ray": "Ray",
        "robot": "the servo board's I2C driver",
    }
    return (
        f"`spotbench {command}` needs the extra [{extra}] ({what[extra]}), not installed here (no module {package!r}): "
        f"pip install 'spotbench[{extra}]' (from a checkout: pip install -c constraints.txt '.[{extra}]')"
    )


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message instead of the usage block, and every option's
    default in the help."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see '{self.prog} --help')")


# --- walk -------------------------------------------------------------------------------------
def _walk(args: argparse.Namespace) -> int:
    from spotbench.commands.walk import walk

    result = walk(
        terrain=args.terrain,
        seconds=args.seconds,
        episodes=args.episodes,
        seed=args.seed,
        randomize=not args.nominal,
        gif=args.gif,
        policy=args.policy,
        gui=args.gui,
        engine=args.engine,
        command=args.command,
        commands=args.commands,
    )
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        from spotbench.commands.walk import print_walk

        print_walk(result)
    return 0


# --- bench ------------------------------------------------------------------------------------
def _bench(args: argparse.Namespace) -> int:
    from spotbench.envs.benchmark import measure

    rows = [
        measure(terrain, steps=args.steps, engine=engine).as_dict()
        for engine in args.engine
        for terrain in args.terrains
    ]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(
            f"{'engine':8} {'terrain':8} {'env steps/s':>12} {'real-time factor':>17} {'physics share':>14} "
            f"{'chip share':>11} {'physics limit':>14}"
        )
        for r in rows:
            print(
                f"{r['engine']:8} {r['terrain']:8} {r['env_steps_per_s']:12.0f} {r['real_time_factor']:17.1f} "
                f"{r['physics_share']:14.2f} {r['chip_share']:11.2f} {r['physics_limit_steps_per_s']:14.0f}"
            )
        print(
            "(physics share: wall time inside the engine's step, timed in the env; chip share: in the servo "
            "chip's updates; the rest is the env's own Python; limit: env steps/s if Python cost nothing)"
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="spotbench", description="RL locomotion benchmark for the SpotMicro quadruped (PyBullet).")
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {__version__}", help="print the version and exit"
    )
    sub = parser.add_subparsers(dest="subcommand", required=True, parser_class=_Parser, metavar="COMMAND")

    walk = sub.add_parser(
        "walk",
        help=(
            "run the open-loop Bezier trot (zero action), or a trained policy with --policy, and report distance, "
            "speed, falls and reward terms"
        ),
    )
    walk.add_argument(
        "--policy",
        type=Path,
        metavar="PATH",
        help=(
            "walk this policy instead of the open-loop gait: a finished run directory, or an export "
            "(spotbench export); its sensing and gait come with it"
        ),
    )
    walk.add_argument("--terrain", choices=TERRAINS, default="flat", help="ground to walk on")
    walk.add_argument("--seconds", type=positive_float, default=10.0, help="episode length (s)")
    walk.add_argument("--episodes", type=positive_int, default=3, help="episodes to run, seeds SEED, SEED+1, ...")
    walk.add_argument(
        "--seed", type=seed, default=0, help="seed of the first episode (terrain, physics draw, sensor noise)"
    )
    walk.add_argument("--nominal", action="store_true", help="turn domain randomization off")
    walk.add_argument(
        "--engine",
        choices=ENGINES,
        help="physics engine (default: the one the policy was trained in; pybullet for the open-loop gait)",
    )
    walk.add_argument("--gif", type=Path, help="write an animation of the first episode to this .gif file")
    walk.add_argument("--json", action="store_true", help="print a JSON object instead of a table")
    walk.add_argument(
        "--gui", action="store_true", help="show every episode in PyBullet's window, in real time (needs a display)"
    )
    walk.add_argument(
        "--command",
        metavar="VX,VY,WZ",
        help=(
            "steer: walk to this body-velocity command (m/s forward, m/s left, rad/s counter-clockwise), "
            "e.g. 0.2,0,0.5; one starting with a minus sign as --command=-0.1,0,0 (docs/steering.md)"
        ),
    )
    walk.add_argument(
        "--commands",
        metavar="'VX,VY,WZ@T ...'",
        help=(
            "steer through a timed sequence: each command from T seconds on, the first at 0, times "
            "increasing, e.g. '0.2,0,0@0 0,0,0.8@4 0,0,0@8'"
        ),
    )
    walk.set_defaults(func=_walk)

    bench = sub.add_parser("bench", help="environment steps/s and the share of it spent in PyBullet's physics")
    bench.add_argument("--terrains", nargs="+", choices=TERRAINS, default=list(TERRAINS), help="terrains to time")
    bench.add_argument("--steps", type=step_count, default=3000, help="control steps timed per terrain")
    bench.add_argument(
        "--engine", nargs="+", choices=ENGINES, default=[DEFAULT_ENGINE], help="physics engines to time, side by side"
    )
    bench.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    bench.set_defaults(func=_bench)

    for register in _extra_commands():
        register(sub)
    return parser


def _extra_commands() -> list[Callable[[argparse._SubParsersAction], None]]:
    from spotbench.commands import evaluate_cmd, robot_cmd, sim2sim_cmd, stress_cmd, study_cmd, train_cmd

    return [
        train_cmd.register,
        evaluate_cmd.register,
        sim2sim_cmd.register,
        stress_cmd.register,
        study_cmd.register_study,
        study_cmd.register_report,
        robot_cmd.register_export,
        robot_cmd.register_deploy_check,
        robot_cmd.register_robot,
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command. Ctrl-C (SIGINT) stops it and every process it started (spotbench/interrupt.py):
    one line, "interrupted", and exit status 130, whatever its clean-up then met."""
    with interrupt.handling():
        args = None
        try:
            args = build_parser().parse_args(argv)
            return int(args.func(args) or 0)
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt) or interrupt.requested():
                print("spotbench: interrupted", file=sys.stderr)
                return 130
            message = None
            if isinstance(exc, UsageError):
                message = str(exc)
            elif isinstance(exc, ModuleNotFoundError):
                message = missing_extra(exc, getattr(args, "subcommand", None))
            if message is None:
                raise
            print(f"spotbench: error: {message}", file=sys.stderr)
            return 2


if __name__ == "__main__":
    sys.exit(main())
