"""`spotbench evaluate RUN_DIR`: deterministic episodes of a trained policy, metrics to files."""

from __future__ import annotations

import argparse
from pathlib import Path

from spotbench.commands.options import positive_int
from spotbench.scenarios import SENSING, TERRAINS
from spotbench.sim.config import ENGINES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="evaluate a run's final policy deterministically and write per-episode metrics")
    p.add_argument("run_dir", type=Path, help="a finished training run (spotbench train --out)")
    p.add_argument("--episodes", type=positive_int, default=10, help="evaluation episodes, on fixed evaluation seeds")
    p.add_argument("--terrain", choices=TERRAINS, help="terrain to evaluate on (default: the run's own)")
    p.add_argument(
        "--sensing", choices=SENSING, help="sensing to evaluate with (default: the run's own, all its policy reads)"
    )
    p.add_argument("--nominal", action="store_true", help="nominal physics instead of domain randomization")
    p.add_argument(
        "--engine",
        choices=ENGINES,
        help=(
            "physics engine to evaluate in (default: the one the run was trained in; in another, the files go to "
            "RUN_DIR/eval/ENGINE/)"
        ),
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spotbench.evaluate.evaluator import evaluate_run, print_evaluation

    print_evaluation(
        evaluate_run(
            args.run_dir, args.episodes, args.terrain, args.sensing, randomize=not args.nominal, engine=args.engine
        )
    )
    return 0
