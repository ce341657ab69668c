"""`spotbench stress PATH`: a policy and the open-loop gait under perturbations beyond training, each
family at its nominal and increasing levels (spotbench/evaluate/stress.py); given a study
directory, every finished run of it and each scenario's gait that has no eval/stress.json yet
(spotbench/study/stress.py), for the report's robustness section. A policy that takes a command
(a '-steer' run) is judged by its tracking of named commands at every level instead
(--tracking-seeds, --commands)."""

from __future__ import annotations

import argparse
from pathlib import Path

from spotbench.commands.options import positive_int
from spotbench.errors import UsageError
from spotbench.evaluate.stress_families import STRESS_COMMANDS
from spotbench.steering import TRACKING_COMMANDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "stress",
        help="stress a policy beyond its training: sensing, actuation, body, ground, pushes, engine; beside the gait",
    )
    p.add_argument(
        "path",
        type=Path,
        metavar="PATH",
        help=(
            "a finished run directory, a study run keeping its export, or an export (as walk --policy takes), "
            "written to PATH/eval/stress.json for a run; or a study directory: each finished run and each "
            "scenario's open-loop gait, skipping those that have their eval/stress.json"
        ),
    )
    p.add_argument(
        "--episodes",
        type=positive_int,
        help="episodes per condition of a policy that takes no command (default: 12 on flat ground, 20 on rough)",
    )
    p.add_argument(
        "--tracking-seeds",
        type=positive_int,
        metavar="N",
        help="a steering policy only: seeds per named command in each condition (default: 3 on flat ground, 5 on "
        "rough: 4 commands x 3 = 12 episodes per condition, a paper policy's count)",
    )
    p.add_argument(
        "--commands",
        nargs="+",
        metavar="NAME",
        help=f"a steering policy only: the named commands held (default: {' '.join(STRESS_COMMANDS)}); any of "
        f"{', '.join(TRACKING_COMMANDS)}",
    )
    p.add_argument(
        "--families",
        nargs="+",
        metavar="FAMILY",
        help="families or groups to run (default: all): sensing, actuation, body, ground, pushes, engine, or one "
        "family such as imu_noise, friction",
    )
    p.add_argument("--workers", type=positive_int, help="processes in parallel (default: every core)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the result here (an export alone is only printed)")
    p.add_argument("--dry-run", action="store_true", help="print what would run and its cost estimate, run nothing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spotbench.evaluate.stress import (
        default_workers,
        estimate_seconds,
        format_stress,
        stress_path,
        walker_jobs,
    )
    from spotbench.evaluate.stress_families import RESULT_FILE, choose_families
    from spotbench.fileio import write_json
    from spotbench.study.layout import SPEC_FILE

    families = choose_families(args.families)
    workers = args.workers or default_workers()
    if (args.path / SPEC_FILE).is_file():
        from spotbench.study.stress import all_jobs, stress_study, study_targets

        if args.json is not None:
            raise UsageError(f"--json: a study ({args.path / SPEC_FILE}) is written to each RUN/eval/{RESULT_FILE}")
        if args.dry_run:
            targets = study_targets(
                args.path, args.episodes, families, lambda line: None, args.tracking_seeds, args.commands
            )
            jobs = all_jobs(targets)
            episodes = sum(j.episodes for j in jobs)
            print(_cost(len(targets), len(jobs), episodes, estimate_seconds(jobs, workers), workers))
            return 0
        written = stress_study(
            args.path,
            args.episodes,
            families,
            workers,
            log=lambda line: print(line, flush=True),
            tracking_seeds=args.tracking_seeds,
            commands=args.commands,
        )
        print(f"{len(written)} stress results written; `spotbench report {args.path}` shows the robustness section")
        return 0
    if args.dry_run:
        _, policy_jobs, gait_jobs = walker_jobs(args.path, args.episodes, families, args.tracking_seeds, args.commands)
        jobs = [*policy_jobs, *gait_jobs]
        print(_cost(2, len(jobs), sum(j.episodes for j in jobs), estimate_seconds(jobs, workers), workers))
        return 0
    result = stress_path(args.path, args.episodes, families, workers, args.tracking_seeds, args.commands)
    out = args.json or (args.path / "eval" / RESULT_FILE if (args.path / "config.json").is_file() else None)
    if out is not None:
        write_json(out, result)
    print(format_stress(result))
    if out is not None:
        print(f"written: {out}")
    return 0


def _cost(walkers: int, conditions: int, episodes: int, seconds: float, workers: int) -> str:
    return (
        f"{walkers} walkers (policies and open-loop gaits), {conditions} conditions, {episodes} episodes: "
        f"at most {seconds / 3600:.2f} h ({seconds / 60:.0f} min) on {workers} worker{'s' if workers != 1 else ''}"
    )
