"""`spotbench sim2sim PATH`: a policy in both physics engines on the same seeds, with the gap
(spotbench/evaluate/sim2sim.py); given a study directory, every finished run of it that has no
RUN/eval/sim2sim.json yet (spotbench/study/sim2sim.py), for the report's transfer section. A
policy that takes a command (a '-steer' run) is also tracked on the named commands in both
engines (--tracking-seeds, --commands)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from spotbench.commands.options import positive_float, positive_int
from spotbench.errors import UsageError
from spotbench.scenarios import TERRAINS
from spotbench.steering import TRACKING_COMMANDS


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
        help=(
            "a finished run directory, a study run keeping its export, or an export (as walk --policy takes); or a "
            "study directory: each finished run of it, written to RUN/eval/sim2sim.json unless there already"
        ),
    )
    p.add_argument(
        "--episodes",
        type=positive_int,
        help="episodes per engine, on the sim2sim seeds (default: 10; for a study, its evaluation episodes)",
    )
    p.add_argument("--terrain", choices=TERRAINS, help="terrain (default: the one the policy trained on)")
    p.add_argument(
        "--seconds", type=positive_float, help="episode length (default: the run's own; 10 s for an export alone)"
    )
    p.add_argument(
        "--tracking-seeds",
        type=positive_int,
        metavar="N",
        help="a steering policy only: seeds per named command of its tracking in both engines (default: 8, the "
        "tracking evaluation's; 10 commands x 8 seeds x 2 engines = 160 episodes per policy, as many for the gait)",
    )
    p.add_argument(
        "--commands",
        nargs="+",
        metavar="NAME",
        help=f"a steering policy only: the named commands to track (default: all): {', '.join(TRACKING_COMMANDS)}",
    )
    p.add_argument("--json", type=Path, metavar="OUT", help="also write the result, every episode included, here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spotbench.evaluate.sim2sim import format_sim2sim, sim2sim_path
    from spotbench.fileio import write_json

    def progress(line: str) -> None:
        print(f"  {line}", file=sys.stderr, flush=True)

    from spotbench.study.layout import SPEC_FILE

    if (args.path / SPEC_FILE).is_file():
        from spotbench.study.sim2sim import sim2sim_study

        given = [f"--{name}" for name in ("terrain", "seconds", "json") if getattr(args, name) is not None]
        if given:
            raise UsageError(
                f"{' '.join(given)}: a study ({args.path / SPEC_FILE}) is evaluated on each run's own terrain and "
                "episode length, into RUN/eval/sim2sim.json; give one run's directory instead"
            )
        written = sim2sim_study(
            args.path,
            args.episodes,
            log=lambda line: print(line, flush=True),
            progress=progress,
            tracking_seeds=args.tracking_seeds,
            commands=args.commands,
        )
        print(f"{len(written)} sim2sim results written; `spotbench report {args.path}` shows the transfer gap")
        return 0
    result = sim2sim_path(
        args.path,
        args.episodes or 10,
        args.terrain,
        args.seconds,
        progress=progress,
        tracking_seeds=args.tracking_seeds,
        commands=args.commands,
    )
    if args.json is not None:
        write_json(args.json, result)
    print(format_sim2sim(result))
    if args.json is not None:
        print(f"written: {args.json}")
    return 0
