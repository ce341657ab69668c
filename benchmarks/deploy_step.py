"""Microseconds per Controller.step (policy + gait + IK), the robot's control-loop cost, for each
algorithm's exported policy at Table 1's network sizes (ARS linear, SAC and PPO 2x256).

Without arguments it trains each algorithm for a token budget (the networks' sizes, not their
skill, set the cost), exports the runs and times `step` on observations of a real simulated walk;
with export directories it times those. The robot's budget is the 20 ms control period on a
Raspberry Pi, which is several times slower than a workstation core.

    python benchmarks/deploy_step.py [EXPORT_DIR ...] [--steps N]
    python benchmarks/deploy_step.py --smoke     # a hundred steps: that it runs, not how fast
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _exports(folder: Path) -> list[Path]:
    from spotbench.train.export import export_run
    from spotbench.train.tiny import TINY, train_tiny

    return [export_run(train_tiny(algo, folder / algo), folder / f"{algo}-export") for algo in TINY]


def _observations(steps: int) -> list[np.ndarray]:
    """Sensor readings of the open-loop gait walking in the simulator (randomized, noisy)."""
    from spotbench.envs.spot_env import SpotMicroEnv

    env = SpotMicroEnv()
    seen, obs = [], env.reset(seed=0)[0]
    for _ in range(steps):
        seen.append(obs)
        obs, _, terminated, truncated, _ = env.step(np.zeros(14))
        if terminated or truncated:
            obs = env.reset()[0]
    env.close()
    return seen


def _time_us(fn: Callable[[np.ndarray], object], items: list[np.ndarray]) -> float:
    """Median over 5 passes of the mean µs per call."""
    passes = []
    for _ in range(5):
        start = time.perf_counter()
        for item in items:
            fn(item)
        passes.append((time.perf_counter() - start) / len(items) * 1e6)
    return float(np.median(passes))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("exports", nargs="*", type=Path)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--smoke", action="store_true", help="a hundred steps: check that it runs")
    args = parser.parse_args()
    if args.smoke:
        args.steps = 100
    from spotbench.deploy import Controller

    with tempfile.TemporaryDirectory() as tmp:
        exports = args.exports or _exports(Path(tmp))
        observations = _observations(args.steps)
        print(f"{'export':40} {'step us':>9} {'act us':>8} {'pulse_widths us':>16}")
        for export in exports:
            c = Controller.load(export)
            if c.observation_dim != observations[0].size:
                raise SystemExit(
                    f"{export} reads {c.observation_dim} values; this benchmark walks with {observations[0].size}"
                )
            c.reset()
            step = _time_us(c.step, observations)
            act = _time_us(c.act, observations)
            q = c.reset()
            pulses = _time_us(c.pulse_widths, [q] * len(observations))
            sizes = [c.policy.layers[0].weight.shape[1]] + [layer.weight.shape[0] for layer in c.policy.layers]
            label = f"{c.spec['source']['algo']} {'-'.join(map(str, sizes))}" + (f" {export}" if args.exports else "")
            print(f"{label[:40]:40} {step:9.1f} {act:8.1f} {pulses:16.1f}")


if __name__ == "__main__":
    main()
