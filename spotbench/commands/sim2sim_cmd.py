"""`spotbench sim2sim PATH`: a policy in both physics engines on the same seeds, with the gap
(spotbench/evaluate/sim2sim.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from spotbench.commands.options import positive_float, positive_int
from spotbench.scenarios import TERRAINS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim2sim",
        help=(
            "evaluate a policy in PyBullet and in MuJoCo on the same seeds: each metric per engine with the gap, "
            "beside the open-loop gait's"
        ),
    )
    p.add_argument(
        "path",
        type=Path,
        metavar="PATH",
        help="a finished run directory, a study run keeping its export, or an export (as walk --policy takes)",
    )
    p.add_argument("--episodes", type=positive_int, default=10, help="episodes per engine, on the sim2sim seeds")
    p.add_argument("--terrain", choices=TERRAINS, help="terrain (default: the one the policy trained on)")
    p.add_argument(
        "--seconds", type=positive_float, help="episode length (default: the run's own; 10 s for an export alone)"
    )
    p.add_argument("--json", type=Path, metavar="OUT", help="also write the result, every episode included, here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spotbench.evaluate.sim2sim import format_sim2sim, sim2sim_path
    from spotbench.fileio import write_json

    def progress(line: str) -> None:
        print(f"  {line}", file=sys.stderr, flush=True)

    result = sim2sim_path(args.path, args.episodes, args.terrain, args.seconds, progress=progress)
    if args.json is not None:
        write_json(args.json, result)
    print(format_sim2sim(result))
    if args.json is not None:
        print(f"written: {args.json}")
    return 0
