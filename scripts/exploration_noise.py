"""What exploration noise costs on this task, with and without the action filter.

PPO and SAC explore by adding independent Gaussian noise to every action, 50 times a second.
Through the gait, IK and servos that noise becomes joint jerk and foot-placement noise, which
eq. 5 charges. This script measures the open-loop gait's return under such noise, on the same
seeds, in the paper's environment (actions unfiltered) and in spotbench's (a 4 Hz low-pass
between policy and gait, spotbench.gait.action_filter):

    python scripts/exploration_noise.py [--seeds 4]
    python scripts/exploration_noise.py --smoke     # one seed, 0.5 s episodes: that it runs
"""

from __future__ import annotations

import argparse

import numpy as np

from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.gait.bezier import ACTION_DIM, GaitConfig


def episode(env: SpotMicroEnv, seed: int, std: float) -> tuple[float, float, float]:
    """Return, forward term and smoothness term of one episode of noise-only actions."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    total = forward = smooth = 0.0
    for _ in range(env.config.horizon):
        _, r, terminated, truncated, info = env.step(np.clip(rng.normal(0.0, std, ACTION_DIM), -1, 1))
        total += r
        forward += info["reward_terms"]["forward"]
        smooth += info["reward_terms"]["smoothness"]
        if terminated or truncated:
            break
    return total, forward, smooth


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--smoke", action="store_true", help="one seed, 0.5 s episodes: check that it runs")
    args = parser.parse_args()
    horizon = {"horizon": 25} if args.smoke else {}  # control steps of 20 ms
    if args.smoke:
        args.seeds = 1
    seconds = 0.5 if args.smoke else 10
    print(f"mean over seeds 0..{args.seeds - 1}, {seconds:g} s flat episodes, randomization on")
    print(f"{'actions':14} {'noise std':>9} {'return':>8} {'forward':>8} {'smoothness':>11}")
    for label, cutoff in (("unfiltered", 0.0), ("filtered 4 Hz", GaitConfig().action_filter_hz)):
        env = SpotMicroEnv(gait=GaitConfig(action_filter_hz=cutoff), **horizon)
        try:
            for std in (0.0, 0.02, 0.05, 0.1, 0.2):
                rows = np.array([episode(env, seed, std) for seed in range(args.seeds)]).mean(axis=0)
                print(f"{label:14} {std:9.2f} {rows[0]:8.1f} {rows[1]:8.1f} {rows[2]:11.1f}")
        finally:
            env.close()


if __name__ == "__main__":
    main()
