"""`spotbench evaluate RUN_DIR`: deterministic episodes of a trained policy, metrics to files."""

from __future__ import annotations

import argparse
from pathlib import Path

from spotbench.commands.options import positive_int
from spotbench.errors import UsageError
from spotbench.scenarios import SENSING, TERRAINS, is_steering
from spotbench.sim.config import ENGINES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="evaluate a run's final policy deterministically and write per-episode metrics")
    p.add_argument("run_dir", type=Path, help="a finished training run (spotbench train --out)")
    p.add_argument(
        "--episodes",
        type=positive_int,
        help=(
            "evaluation episodes, on fixed evaluation seeds (default 10); for a steering run, seeds per named "
            "command (default 8), its tracking beside the commanded open-loop gait's on the same seeds"
        ),
    )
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

    if _steering(args.run_dir):
        from spotbench.evaluate.tracking import print_tracking, track_run_and_gait
        from spotbench.steering import TRACKING_SEEDS

        for option in ("terrain", "sensing", "engine"):
            if getattr(args, option) is not None:
                raise UsageError(
                    f"--{option}: {args.run_dir} is a steering run, evaluated on its own terrain, sensing and engine "
                    "(spotbench sim2sim and stress take it elsewhere)"
                )
        print_tracking(*track_run_and_gait(args.run_dir, args.episodes or TRACKING_SEEDS, randomize=not args.nominal))
        return 0
    print_evaluation(
        evaluate_run(
            args.run_dir,
            args.episodes or 10,
            args.terrain,
            args.sensing,
            randomize=not args.nominal,
            engine=args.engine,
        )
    )
    return 0


def _steering(run_dir: Path) -> bool:
    """Whether the run at `run_dir` trained in a steering scenario (False where it is no run: the
    evaluator says what is wrong with it)."""
    from spotbench.fileio import read_json

    config = run_dir / "config.json"
    if not config.is_file():
        return False
    record = read_json(config, what="a training run's config.json")
    try:
        return isinstance(record, dict) and is_steering(str(record.get("scenario")))
    except ValueError:
        return False
