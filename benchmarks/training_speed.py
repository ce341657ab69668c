"""Training throughput per algorithm on this machine, and SAC's update bound.

For ARS and PPO: environment steps per second of a short training run with one worker and with K
(a run's cost per step depends on the cores it holds, and studies that run several jobs at once
give each one worker). For SAC at one gradient step per environment step: its training rate
beside the rate of its gradient updates alone (`model.train` on a filled buffer, the study's own
SAC), which bounds it on a CPU.

With --record, the rates (and `spotbench bench`'s evaluation rates) go into
spotbench/study/rates.json, in place of this CPU's earlier ones and beside other CPUs', from which
`spotbench study --dry-run` estimates a study's cost.

    python benchmarks/training_speed.py [--workers K] [--record]
    python benchmarks/training_speed.py --smoke     # a few hundred steps each: that it runs, not how fast
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import torch
from sac_speed import updates_per_s

from spotbench.envs.benchmark import measure
from spotbench.machine import cpu_record, describe, machine_line
from spotbench.study.estimate import RATES_FILE, record_rates
from spotbench.train.runner import train

RUNS = {"ars": (128_000, {}), "ppo": (16_384, {}), "sac": (3_000, {"learning_starts": 100, "actor_delay": 100})}
"""Per algorithm: the env steps timed and the hyperparameter overrides. SAC's actor starts
learning after 100 updates, not 10,000 (SACParams.actor_delay), so that the 3,000 steps time the
update that a run makes for all but its first 10,000 steps, the critic's and the actor's: the
critic's alone is cheaper (a 300 k steering run's first 15 k steps, 10 k of them critic-only
updates, took 251 s; its next 15 k, 296 s)."""
SMOKE = {
    "ars": (400, {"n_delta": 2, "n_top": 1}),
    "ppo": (512, {"rollout_length": 256, "batch_size": 64}),
    "sac": (200, {"learning_starts": 100, "buffer_size": 1000, "actor_delay": 50}),
}
SMOKE_HORIZON = 50
"""--smoke: 50-step episodes, so that an ARS update takes 2 x 2 x 50 steps."""


def _rate(algo: str, steps: int, workers: int, overrides: dict, folder: Path, horizon: int | None = None) -> float:
    start = time.perf_counter()
    train(
        algo,
        "flat-contact",
        0,
        steps,
        folder / algo,
        workers=workers,
        eval_every=10**9,
        eval_episodes=1,
        hyperparams=overrides,
        horizon=horizon,
        progress=False,
    )
    status = json.loads((folder / algo / "status.json").read_text())
    return status["env_steps"] / (time.perf_counter() - start)


def record(rows: dict[str, dict[int, float]]) -> None:
    """The measured rates, with the machine they were measured on, for the dry-run estimate: in
    place of this CPU's earlier measurement, beside other CPUs'."""
    record_rates(
        {
            "machine": f"{machine_line()}, Python {platform.python_version()}, torch {torch.__version__}",
            "cpu": cpu_record(),
            "source": "benchmarks/training_speed.py --record",
            "train": {
                algo: [{"env_steps_per_s": round(rate, 1), "workers": w} for w, rate in by_workers.items()]
                for algo, by_workers in rows.items()
            },
            "eval_env_steps_per_s": {
                terrain: round(measure(terrain).env_steps_per_s, 1) for terrain in ("flat", "rough")
            },
        }
    )
    print(f"rates of {describe(cpu_record())} written to {RATES_FILE}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--record", action="store_true", help="write the rates into spotbench/study/rates.json")
    parser.add_argument("--smoke", action="store_true", help="a few hundred steps each: check that it runs")
    args = parser.parse_args()
    if args.smoke and args.record:
        parser.error("--smoke rates are not rates: they cannot be recorded")
    torch.set_num_threads(1)
    runs = SMOKE if args.smoke else RUNS
    folder = Path(tempfile.mkdtemp(prefix="spotbench-speed-"))
    try:
        horizon = SMOKE_HORIZON if args.smoke else None
        rows: dict[str, dict[int, float]] = {}  # algorithm -> {workers: env steps/s}, as Rates.train
        for algo, (steps, overrides) in runs.items():
            for workers in [1] if algo == "sac" else sorted({1, args.workers}):
                rate = _rate(algo, steps, workers, overrides, folder / str(workers), horizon)
                rows.setdefault(algo, {})[workers] = rate
        bound = updates_per_s(updates=20) if args.smoke else updates_per_s()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print(f"{'algo':5} {'workers':>7} {'env steps/s':>12}")
    for algo, by_workers in rows.items():
        for workers, rate in by_workers.items():
            print(f"{algo:5} {workers:7d} {rate:12.0f}")
    print(
        f"SAC gradient updates/s alone (batch 256, 2x256, 1 torch thread): {bound:.0f}; "
        f"SAC training runs at {rows['sac'][1] / bound:.0%} of that bound"
    )
    if args.record:
        record(rows)


if __name__ == "__main__":
    main()
