"""TrainSpec: everything that defines a training run, validated before anything is written: what
the CLI and a study job build, what a run's config.json records and what resuming it compares."""

from __future__ import annotations

import json
import os
import platform
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import torch

import spotbench
from spotbench.envs.config import EnvConfig, env_config_for
from spotbench.errors import UsageError
from spotbench.seeds import LEARNING_CURVE
from spotbench.seeds import block as seeds_block
from spotbench.train.fingerprint import provenance
from spotbench.train.hyperparams import ALGORITHMS, ARSParams, PPOParams, SACParams, params_for

DEFAULT_EVAL_POINTS = 20


def versions(engine: str = "pybullet") -> dict[str, str]:
    """The versions of what computes a run; MuJoCo's too for a run in MuJoCo."""
    from importlib.metadata import version

    import gymnasium
    import sb3_contrib
    import stable_baselines3

    engines = {"mujoco": version("mujoco")} if engine == "mujoco" else {}
    return {
        "python": platform.python_version(),
        "spotbench": spotbench.__version__,
        "numpy": np.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
        "pybullet": version("pybullet"),
        **engines,
    }


@dataclass(frozen=True)
class TrainSpec:
    """Everything that defines a training run, validated: what the CLI and a study job build,
    what config.json stores and what resume compares."""

    algo: str
    scenario: str
    seed: int
    total_steps: int
    params: ARSParams | SACParams | PPOParams
    config: EnvConfig
    workers: int
    eval_every: int
    eval_episodes: int
    threads: int = 1
    device: str = "cpu"
    """torch device of the networks (resolved: cpu or cuda; spotbench.train.device)."""
    milestones: tuple[int, ...] = ()
    """Shorter budgets whose final policy the run keeps on the way (spotbench.train.milestones);
    they change nothing the run computes, so they are no resume key."""

    @classmethod
    def create(
        cls,
        algo: str,
        scenario_id: str,
        seed: int,
        total_steps: int,
        *,
        workers: int | None = None,
        eval_every: int | None = None,
        eval_episodes: int = 5,
        horizon: int | None = None,
        hyperparams: dict[str, Any] | None = None,
        env_overrides: dict[str, Any] | None = None,
        threads: int = 1,
        device: str = "cpu",
        milestones: tuple[int, ...] = (),
    ) -> TrainSpec:
        """Validate every argument (UsageError naming the bad one) before anything is written."""
        if algo not in ALGORITHMS:
            raise UsageError(f"unknown algorithm {algo!r}: choose one of {', '.join(ALGORITHMS)}")
        for name, value in (
            ("the step budget", total_steps),
            ("eval episodes", eval_episodes),
            ("torch threads", threads),
        ):
            if value < 1:
                raise UsageError(f"{name} must be positive, got {value}")
        workers = workers if workers is not None else (os.cpu_count() or 1)
        if workers < 1:
            raise UsageError(f"workers must be positive, got {workers}")
        eval_every = eval_every if eval_every is not None else max(1, total_steps // DEFAULT_EVAL_POINTS)
        if eval_every < 1:
            raise UsageError(f"eval interval must be positive, got {eval_every}")
        config = env_config_for(scenario_id, horizon, **(env_overrides or {}))
        params = params_for(algo, hyperparams)
        if isinstance(params, SACParams):
            params = replace(params, precision=_sac_precision(params, device))
        if isinstance(params, ARSParams) and total_steps < ars_update_cost(params, config):
            raise UsageError(
                f"ARS needs at least 2 x {params.n_delta} directions x {config.horizon} steps = "
                f"{ars_update_cost(params, config)} env steps for one update; the budget is {total_steps}"
            )
        milestones = tuple(sorted(set(int(m) for m in milestones)))
        if milestones and not 0 < milestones[0] <= milestones[-1] < total_steps:
            raise UsageError(f"milestones must lie between 0 and the budget {total_steps}, got {list(milestones)}")
        return cls(
            algo,
            scenario_id,
            seed,
            total_steps,
            params,
            config,
            workers,
            eval_every,
            eval_episodes,
            threads,
            device,
            milestones,
        )

    @property
    def eval_seeds(self) -> list[int]:
        return seeds_block(LEARNING_CURVE, self.eval_episodes)

    def record(self) -> dict[str, Any]:
        """config.json's content; RESUME_KEYS of it must match for a run to be continued."""
        return {
            "algo": self.algo,
            "scenario": self.scenario,
            "seed": self.seed,
            "total_steps": self.total_steps,
            "workers": self.workers,
            "device": self.device,
            "eval_every": self.eval_every,
            "eval_seeds": self.eval_seeds,
            "hyperparams": asdict(self.params),
            "env": asdict(self.config),
            "versions": versions(self.config.engine),
            **provenance(self.algo, self.params, self.config),  # commit and fingerprint (train/fingerprint.py)
            # only where there are any, so that a run without milestones records what it always did
            **({"milestones": list(self.milestones)} if self.milestones else {}),
        }


RESUME_KEYS = ("algo", "scenario", "seed", "total_steps", "hyperparams", "env", "eval_every", "eval_seeds")
"""What must be identical for a run directory to be continued or accepted as finished."""


def _sac_precision(params: SACParams, device: str) -> str:
    """The precision a SAC run trains at, resolved here so that config.json records it."""
    from spotbench.train.precision import resolve_precision
    from spotbench.train.sac import UPDATES

    if params.update not in UPDATES:
        raise UsageError(f"unknown SAC update {params.update!r}: choose one of {', '.join(UPDATES)}")
    if params.update == "sb3":
        if params.precision not in ("auto", "float32"):
            raise UsageError(f"SB3's own SAC update runs in float32 only, got precision {params.precision!r}")
        return "float32"
    return resolve_precision(params.precision, device)


def ars_update_cost(params: ARSParams, config: EnvConfig) -> int:
    """Most env steps one ARS update can take: +/- rollouts of a full horizon per direction."""
    return 2 * params.n_delta * config.horizon


def json_round_trip(value: Any) -> Any:
    """A value as it reads back from JSON (tuples become lists), for comparing configs."""
    return json.loads(json.dumps(value))
