"""`spotbench study` and `spotbench report`."""

from __future__ import annotations

import argparse
from pathlib import Path

from spotbench.commands.options import positive_int
from spotbench.scenarios import SENSING, TERRAINS
from spotbench.study.spec import PRESETS
from spotbench.train.hyperparams import ALGORITHMS


def register_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="train and evaluate the grid algorithms x terrains x sensing x seeds (resumable)")
    p.add_argument(
        "--preset", choices=tuple(PRESETS), default="quick", help="quick (under 30 min on 2 cores) or paper (the full grid)"
    )
    p.add_argument("--out", type=Path, required=True, help="study directory (rerun with the same one to resume)")
    p.add_argument("--algos", nargs="+", choices=ALGORITHMS, help="algorithms to train (default: the preset's)")
    p.add_argument("--terrains", nargs="+", choices=TERRAINS, help="training terrains (default: the preset's)")
    p.add_argument("--sensing", nargs="+", choices=SENSING, help="sensing scenarios (default: the preset's)")
    p.add_argument("--seeds", type=positive_int, help="number of seeds, 0 .. N-1 (default: the preset's)")
    p.add_argument(
        "--steps", type=positive_int, help="env steps per run, the same for every algorithm (default: the preset's)"
    )
    p.add_argument("--workers", type=positive_int, help="environment workers per run (default: the preset's)")
    p.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_study_cmd)


def register_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="figures and report.md for a study directory")
    p.add_argument(
        "study_dir", type=Path, help="a study directory (spotbench study --out); the report goes into its report/"
    )
    p.set_defaults(func=run_report_cmd)


def run_study_cmd(args: argparse.Namespace) -> int:
    from spotbench.report.build import write_report
    from spotbench.study.runner import run_study
    from spotbench.study.spec import make_spec

    spec = make_spec(args.preset, algos=args.algos, terrains=args.terrains, sensing=args.sensing, seeds=args.seeds, steps=args.steps, workers=args.workers)
    study = run_study(spec, args.out, progress=not args.no_progress)
    print(f"study finished: {study}")
    if not args.no_report:
        print(f"report: {write_report(study)}")
    return 0


def run_report_cmd(args: argparse.Namespace) -> int:
    from spotbench.report.build import write_report

    print(f"report: {write_report(args.study_dir)}")
    return 0
