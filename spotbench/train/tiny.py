"""Trained runs of seconds each: real policies that do something, for the tests, the benchmarks'
default inputs and their --smoke modes, so that each of them need not train its own way.

Flat ground with contact sensing, 50-step episodes, seed 0, one evaluation at the end, and each
algorithm's smallest sensible update (ARS: 4 directions; SAC: a short warm-up; PPO: 512-step
rollouts): not policies to walk with, policies whose files, exports and commands are real.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from spotbench.train.runner import train

TINY_SCENARIO = "flat-contact"
TINY_HORIZON = 50
TINY: dict[str, tuple[dict[str, Any], int]] = {
    "ars": ({"n_delta": 4, "n_top": 2}, 800),
    "sac": ({"learning_starts": 100, "buffer_size": 2000}, 300),
    "ppo": ({"rollout_length": 512, "batch_size": 128}, 1024),
}
"""algo -> (hyperparameter overrides, env steps)."""


def train_tiny(
    algo: str,
    out_dir: Path,
    overrides: dict[str, Any] | None = None,
    steps: int | None = None,
    scenario: str = TINY_SCENARIO,
    **options: Any,
) -> Path:
    """A tiny run of `algo` into `out_dir` (TINY's overrides with `overrides` on top, TINY's budget
    unless `steps`) in `scenario` (a steering one, e.g. 'flat-no-contact-steer', for a policy that
    takes a command); `options` go to spotbench.train.runner.train (e.g. env_overrides). Returns the
    run directory."""
    defaults, budget = TINY[algo]
    steps = steps or budget
    return train(
        algo,
        scenario,
        0,
        steps,
        out_dir,
        workers=1,
        eval_every=steps,
        eval_episodes=1,
        horizon=TINY_HORIZON,
        hyperparams={**defaults, **(overrides or {})},
        progress=False,
        **options,
    )
