"""`spotbench study` and `spotbench report`."""

from __future__ import annotations

import argparse
from pathlib import Path

from spotbench.envs.config import SENSING, TERRAINS
from spotbench.train.hyperparams import ALGORITHMS


def register_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="train and evaluate the grid algorithms x terrains x sensing x seeds (resumable)")
    p.add_argument("--preset", default="quick", help="quick (under 30 min here) or paper (the paper's grid)")
    p.add_argument("--out", type=Path, required=True, help="study directory")
    p.add_argument("--algos", nargs="+", help=f"subset of {' '.join(ALGORITHMS)}")
    p.add_argument("--terrains", nargs="+", help=f"subset of {' '.join(TERRAINS)}")
    p.add_argument("--sensing", nargs="+", help=f"subset of {' '.join(SENSING)}")
    p.add_argument("--seeds", type=int, help="number of seeds (0 .. N-1)")
    p.add_argument("--steps", type=int, help="env steps per run (the same for every algorithm)")
    p.add_argument("--workers", type=int, help="environment workers per run")
    p.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run_study_cmd)


def register_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="figures and report.md for a study directory")
    p.add_argument("study_dir", type=Path)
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
