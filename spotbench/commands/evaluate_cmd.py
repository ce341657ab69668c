"""`spotbench evaluate RUN_DIR`: deterministic episodes of a trained policy, metrics to files."""

from __future__ import annotations

import argparse
from pathlib import Path

from spotbench.envs.config import SENSING, TERRAINS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="evaluate a run's final policy deterministically and write per-episode metrics")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--terrain", choices=TERRAINS, help="default: the run's own")
    p.add_argument("--sensing", choices=SENSING, help="default: the run's own")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--randomize", dest="randomize", action="store_true", default=True, help="domain randomization on (default)")
    group.add_argument("--nominal", dest="randomize", action="store_false", help="nominal physics")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spotbench.evaluate.evaluator import evaluate_run, print_evaluation

    print_evaluation(evaluate_run(args.run_dir, args.episodes, args.terrain, args.sensing, args.randomize))
    return 0
