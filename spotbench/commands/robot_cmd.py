"""`spotbench export` and `spotbench deploy-check`: the robot side's commands. Registration only;
the work (which loads torch, Stable-Baselines3 and PyBullet) is imported when a command runs, so
that `spotbench --help` stays light."""

from __future__ import annotations

import argparse
from pathlib import Path

from spotbench.commands.options import positive_int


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
    from spotbench.train.export import export_run

    out = export_run(args.run_dir, args.out, force=args.force)
    print(
        f"exported {args.run_dir} -> {out}: controller.json, arrays.npz, servos.json "
        "(DS3218 default: calibrate it for your robot, see docs/robot.md)"
    )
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
