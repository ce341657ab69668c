"""Training throughput per algorithm on this machine, and SAC's update bound.

For ARS and PPO: environment steps per second of a short training run with K workers. For SAC at
one gradient step per environment step: its training rate beside the rate of its gradient updates
alone (`model.train` on a filled buffer), which bounds it on a CPU.

    python benchmarks/training_speed.py [--workers K]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import torch

from spotbench.train.runner import train


def _rate(algo: str, steps: int, workers: int, overrides: dict, folder: Path) -> float:
    start = time.perf_counter()
    train(algo, "flat-contact", 0, steps, folder / algo, workers=workers, eval_every=10**9, eval_episodes=1, hyperparams=overrides, progress=False)
    status = json.loads((folder / algo / "status.json").read_text())
    return status["env_steps"] / (time.perf_counter() - start)


def sac_update_rate(updates: int = 300) -> float:
    from stable_baselines3 import SAC

    from spotbench.envs.spot_env import SpotMicroEnv
    from spotbench.train.hyperparams import TABLE1

    p = TABLE1["sac"]
    env = SpotMicroEnv()
    model = SAC("MlpPolicy", env, learning_rate=p.learning_rate, buffer_size=20_000, batch_size=p.batch_size, tau=p.tau, gamma=p.gamma, ent_coef=f"auto_{p.initial_entropy_coefficient}", policy_kwargs={"net_arch": list(p.net_arch)}, learning_starts=1000, device="cpu", seed=0)
    model.learn(1100)
    start = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=p.batch_size)
    env.close()
    return updates / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    torch.set_num_threads(1)
    folder = Path(tempfile.mkdtemp(prefix="spotbench-speed-"))
    try:
        rows = {
            "ars": (_rate("ars", 128_000, args.workers, {}, folder), args.workers),
            "ppo": (_rate("ppo", 16_384, args.workers, {}, folder), args.workers),
            "sac": (_rate("sac", 3_000, 1, {"learning_starts": 100}, folder), 1),
        }
        bound = sac_update_rate()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print(f"{'algo':5} {'workers':>7} {'env steps/s':>12}")
    for algo, (rate, workers) in rows.items():
        print(f"{algo:5} {workers:7d} {rate:12.0f}")
    print(f"SAC gradient updates/s alone (batch 256, 2x256, 1 torch thread): {bound:.0f}; SAC training runs at {rows['sac'][0] / bound:.0%} of that bound")


if __name__ == "__main__":
    main()
