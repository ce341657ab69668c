"""Why PPO and SAC stall where ARS learns: what exploration noise costs in this task.

PPO and SAC explore by adding independent Gaussian noise to every action, 50 times a second.
On a position-controlled gait that noise becomes joint jerk, which eq. 5's smoothness term
charges. This script measures the return of the open-loop gait under such noise: i.i.d. per step,
and the same noise held for 10 steps (temporally correlated, as gSDE or parameter noise gives),
against the noise-free gait, on the same seeds.

    python scripts/exploration_noise.py
"""

from __future__ import annotations

import numpy as np

from spotbench.envs.spot_env import SpotMicroEnv


def episode_return(env: SpotMicroEnv, seed: int, std: float, hold: int) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    total = smooth = 0.0
    noise = np.zeros(14)
    for t in range(env.config.horizon):
        if std and t % hold == 0:
            noise = rng.normal(0.0, std, 14)
        _, r, terminated, truncated, info = env.step(np.clip(noise, -1, 1))
        total += r
        smooth += info["reward_terms"]["smoothness"]
        if terminated or truncated:
            break
    return total, smooth


def main() -> None:
    env = SpotMicroEnv()
    seeds = range(5)
    print(f"{'noise':28} {'return':>8} {'smoothness term':>16}")
    for label, std, hold in (
        ("none (open-loop gait)", 0.0, 1),
        ("std 0.2, new every step", 0.2, 1),
        ("std 0.2, held 10 steps", 0.2, 10),
    ):
        rows = np.array([episode_return(env, s, std, hold) for s in seeds])
        print(f"{label:28} {rows[:, 0].mean():8.1f} {rows[:, 1].mean():16.1f}")
    env.close()


if __name__ == "__main__":
    main()
