"""The per-algorithm builders: each algorithm's SB3 model from its Table 1 dataclass
(train/hyperparams.py), the environments it collects from, and a run's model reloaded from its
checkpoint."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from spotbench.envs.config import EnvConfig
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.train.hyperparams import ARSParams, PPOParams, SACParams
from spotbench.train.policies import MODEL_FILE, NORMALIZER_FILE, algorithm_class
from spotbench.train.rundir import RunDir
from spotbench.train.spec import TrainSpec


def make_env(config: EnvConfig) -> SpotMicroEnv:
    return SpotMicroEnv(config=config)


def vec_env(config: EnvConfig, workers: int = 1) -> VecEnv:
    """`workers` environments, in subprocesses when there is more than one."""
    factories = [partial(make_env, config)] * workers
    return SubprocVecEnv(factories, start_method="fork") if workers > 1 else DummyVecEnv(factories)


def training_env(params: Any, config: EnvConfig, workers: int) -> VecEnv:
    """The environments an algorithm collects from, wrapped in its normalization."""
    norm_reward = bool(getattr(params, "normalize_rewards", False))
    if params.normalize_observations or norm_reward:
        return VecNormalize(
            vec_env(config, workers),
            norm_obs=params.normalize_observations,
            norm_reward=norm_reward,
            gamma=getattr(params, "gamma", 0.99),
        )
    return vec_env(config, workers)


def _sb3_common(spec: TrainSpec, tensorboard: Path | None) -> dict[str, Any]:
    return {
        "seed": spec.seed,
        "device": spec.device,
        "verbose": 0,
        "tensorboard_log": str(tensorboard) if tensorboard else None,
    }


def _build_ars(p: ARSParams, env: VecEnv, common: dict[str, Any]) -> BaseAlgorithm:
    from sb3_contrib import ARS

    return ARS(
        "LinearPolicy",
        env,
        n_delta=p.n_delta,
        n_top=p.n_top,
        learning_rate=p.learning_rate,
        delta_std=p.delta_std,
        zero_policy=p.zero_policy,
        **common,
    )


def _build_sac(p: SACParams, env: VecEnv, common: dict[str, Any]) -> BaseAlgorithm:
    from spotbench.train.sac import SmoothSAC

    model = SmoothSAC(
        "MlpPolicy",
        env,
        learning_rate=p.learning_rate,
        buffer_size=p.buffer_size,
        learning_starts=p.learning_starts,
        batch_size=p.batch_size,
        tau=p.tau,
        gamma=p.gamma,
        gradient_steps=p.gradient_steps,
        train_freq=p.train_freq,
        actor_delay=p.actor_delay,
        actor_learning_rate=p.actor_learning_rate,
        n_steps=p.n_steps,
        temporal_smoothness=p.temporal_smoothness,
        spatial_smoothness=p.spatial_smoothness,
        spatial_sigma=p.spatial_sigma,
        update=p.update,
        precision=p.precision,
        ent_coef=f"auto_{p.initial_entropy_coefficient}",
        target_entropy=p.target_entropy_per_action * int(np.prod(env.action_space.shape)),
        # The lean update's Adam: SB3's optimizer with its fused kernel (one call per network).
        policy_kwargs={"net_arch": list(p.net_arch), "optimizer_kwargs": {"fused": p.update == "lean"}},
        **common,
    )
    # Start where ARS (zero policy) and PPO (output layer scaled by 0.01) start: at the
    # open-loop gait, mean action ~0; and explore with a state-independent std of
    # initial_action_std (before tanh). PyTorch's default init of the mean head alone made
    # SAC's first deterministic policy fall in 2 of 3 episodes.
    with torch.no_grad():
        model.actor.mu.weight.mul_(0.01)
        model.actor.mu.bias.zero_()
        model.actor.log_std.weight.zero_()
        model.actor.log_std.bias.fill_(float(np.log(p.initial_action_std)))
    return model


def _build_ppo(p: PPOParams, env: VecEnv, common: dict[str, Any]) -> BaseAlgorithm:
    from stable_baselines3 import PPO

    return PPO(
        "MlpPolicy",
        env,
        learning_rate=p.learning_rate,
        n_steps=max(1, p.rollout_length // env.num_envs),
        batch_size=p.batch_size,
        n_epochs=p.n_epochs,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        clip_range=p.clip_range,
        policy_kwargs={
            "net_arch": {"pi": list(p.net_arch), "vf": list(p.net_arch)},
            "log_std_init": float(np.log(p.initial_action_std)),
        },
        **common,
    )


_BUILDERS: dict[str, Callable[[Any, VecEnv, dict[str, Any]], BaseAlgorithm]] = {
    "ars": _build_ars,
    "sac": _build_sac,
    "ppo": _build_ppo,
}
"""One builder per algorithm, each driven by its Table 1 dataclass (train/hyperparams.py)."""


def _collector_count(spec: TrainSpec) -> int:
    """Environments an algorithm collects from in-process: PPO's rollout workers; ARS spreads its
    rollouts over AsyncEval workers instead, and SAC collects from one."""
    return spec.workers if spec.algo == "ppo" else 1


def build(spec: TrainSpec, config: EnvConfig, tensorboard: Path | None) -> tuple[BaseAlgorithm, VecEnv]:
    env = training_env(spec.params, config, _collector_count(spec))
    return _BUILDERS[spec.algo](spec.params, env, _sb3_common(spec, tensorboard)), env


def load_checkpoint(
    spec: TrainSpec, run: RunDir, config: EnvConfig, tensorboard: Path | None
) -> tuple[BaseAlgorithm, VecEnv]:
    algo, seed = spec.algo, spec.seed
    ckpt = run.checkpoint
    cls = algorithm_class(algo)
    n_envs = _collector_count(spec)
    if (ckpt / NORMALIZER_FILE).is_file():
        env: VecEnv = VecNormalize.load(str(ckpt / NORMALIZER_FILE), vec_env(config, n_envs))
    else:
        env = vec_env(config, n_envs)
    try:
        model = cls.load(
            ckpt / MODEL_FILE, env=env, device=spec.device, tensorboard_log=str(tensorboard) if tensorboard else None
        )
        if algo == "sac" and (ckpt / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    except (ValueError, OSError, EOFError, KeyError) as exc:
        env.close()
        raise UsageError(f"corrupt checkpoint in {ckpt}: {exc}; rerun with --force to start over") from None
    model.set_random_seed(seed + model.num_timesteps)
    return model, env
