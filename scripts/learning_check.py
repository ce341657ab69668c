"""Does each algorithm learn? Trains ARS, SAC and PPO on flat terrain with contact sensing and
checks that the final policy's return beats the open-loop gait by more than twice the evaluation
noise, paired over the same evaluation seeds (terrain, physics draw and sensor noise identical):

    improvement = mean_i(R_policy,i - R_open_loop,i),  noise = std_i(...) / sqrt(n)

Budgets differ per algorithm here, because on a 2-core machine SAC's one gradient step per env step
runs at ~70 steps/s while ARS and PPO run at ~1000: this is a check that each learns, not the
comparison (the study gives all three the same budget).

    python scripts/learning_check.py --out runs/learning_check
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from spotbench.envs.rollout import evaluate_policy, open_loop_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.train.policies import load_policy
from spotbench.train.runner import env_config_for, train

DEFAULT_BUDGETS = {"ars": 640_000, "ppo": 200_000, "sac": 50_000}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/learning_check"))
    parser.add_argument("--algos", nargs="+", default=list(DEFAULT_BUDGETS))
    parser.add_argument("--budget", action="append", default=[], metavar="ALGO=STEPS")
    parser.add_argument("--episodes", type=int, default=10, help="final paired evaluation episodes")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    budgets = dict(DEFAULT_BUDGETS)
    for item in args.budget:
        algo, _, steps = item.partition("=")
        budgets[algo] = int(steps)
    config = env_config_for("flat-contact")
    seeds = [2_000_000 + i for i in range(args.episodes)]
    env = SpotMicroEnv(config=config)
    base = np.array([m.episode_return for m in evaluate_policy(env, open_loop_policy(), seeds)])
    results = {}
    for algo in args.algos:
        run_dir = args.out / algo
        start = time.time()
        train(algo, "flat-contact", 0, budgets[algo], run_dir, workers=args.workers, eval_every=budgets[algo] // 10, threads=2 if algo == "sac" else 1, resume=True, progress=False)
        returns = np.array([m.episode_return for m in evaluate_policy(env, load_policy(run_dir), seeds)])
        diff = returns - base
        noise = float(diff.std(ddof=1) / np.sqrt(len(diff)))
        status = json.loads((run_dir / "status.json").read_text())
        results[algo] = {
            "budget": budgets[algo],
            "env_steps": status["env_steps"],
            "train_wall_s": status["wall_s"],
            "this_call_s": time.time() - start,
            "open_loop_return": float(base.mean()),
            "policy_return": float(returns.mean()),
            "improvement": float(diff.mean()),
            "noise": noise,
            "learned": bool(diff.mean() > 2 * noise),
        }
        print(json.dumps({algo: results[algo]}), flush=True)
    env.close()
    (args.out / "learning_check.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"{'algo':5} {'budget':>8} {'wall s':>7} {'open loop':>10} {'policy':>8} {'gain':>8} {'2x noise':>9} learned")
    for algo, r in results.items():
        print(f"{algo:5} {r['budget']:8d} {r['train_wall_s']:7.0f} {r['open_loop_return']:10.1f} {r['policy_return']:8.1f} {r['improvement']:8.1f} {2 * r['noise']:9.1f} {r['learned']}")


if __name__ == "__main__":
    main()
