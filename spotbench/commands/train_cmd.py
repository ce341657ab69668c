"""`spotbench train`: one command for ARS, SAC and PPO."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

from spotbench.commands.options import positive_int, seed, step_count
from spotbench.errors import UsageError
from spotbench.scenarios import SENSING, TERRAINS, scenario_name
from spotbench.sim.config import DEFAULT_ENGINE, ENGINES
from spotbench.train.device import DEVICES
from spotbench.train.hyperparams import ALGORITHMS


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """`--set n_delta=8 --set net_arch=[64,64] --set update=sb3` -> {'n_delta': 8, 'net_arch': [64, 64],
    'update': 'sb3'}."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set expects NAME=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            if not re.fullmatch(r"[A-Za-z_][\w.-]*", value):
                raise UsageError(f"--set {key}: {value!r} is not a number, list, true/false or a name") from None
            out[key] = value  # a name, e.g. --set update=sb3
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train ARS, SAC or PPO in one scenario with Table 1's hyperparameters")
    p.add_argument("--algo", required=True, choices=ALGORITHMS, help="algorithm")
    p.add_argument("--terrain", choices=TERRAINS, default="flat", help="training terrain")
    p.add_argument("--sensing", choices=SENSING, default="contact", help="with or without the 4 foot-contact readings")
    p.add_argument(
        "--steer",
        action="store_true",
        help="train to follow velocity commands (the '-steer' scenario, docs/steering.md) instead of the paper's task",
    )
    p.add_argument("--seed", type=seed, default=0, help="training seed")
    p.add_argument(
        "--engine", choices=ENGINES, default=DEFAULT_ENGINE, help="physics engine to train in (recorded in config.json)"
    )
    p.add_argument(
        "--steps",
        type=step_count,
        default=4_000_000,
        help="environment-step budget (every step counts): 300000, 300_000, 3e5, 300k or 4M",
    )
    p.add_argument("--out", type=Path, required=True, help="run directory")
    p.add_argument(
        "--workers", type=positive_int, help="parallel environment workers (ARS rollouts, PPO) (default: all cores)"
    )
    p.add_argument("--eval-every", type=step_count, help="env steps between evaluations (default: budget / 20)")
    p.add_argument("--eval-episodes", type=positive_int, default=5, help="episodes per learning-curve point")
    p.add_argument(
        "--horizon", type=positive_int, help="episode length in control steps (default: 500, for every algorithm)"
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a Table 1 hyperparameter (recorded in config.json); repeatable",
    )
    p.add_argument("--threads", type=positive_int, default=1, help="torch threads")
    p.add_argument(
        "--device",
        choices=DEVICES,
        default="cpu",
        help="torch device (recorded in config.json); cuda without a CUDA device is an error",
    )
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last checkpoint")
    p.add_argument("--force", action="store_true", help="delete an existing run directory and start over")
    p.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs into the run directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from spotbench.train.device import resolve_device
    from spotbench.train.runner import train

    path = train(
        args.algo,
        scenario_name(args.terrain, args.sensing, args.steer),
        args.seed,
        args.steps,
        args.out,
        workers=args.workers,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        horizon=args.horizon,
        hyperparams=parse_overrides(args.overrides),
        env_overrides={"engine": args.engine},
        resume=args.resume,
        force=args.force,
        tensorboard=args.tensorboard,
        threads=args.threads,
        device=resolve_device(args.device),
        progress=not args.no_progress,
    )
    status = json.loads((path / "status.json").read_text())
    print(
        f"run finished: {path} ({status['env_steps']} env steps, {status['wall_s']:.0f} s); "
        f"curve: {path / 'learning_curve.csv'}"
    )
    return 0
