"""One entry point that trains ARS, SAC or PPO under identical conditions.

Identical conditions: the same environment configuration (scenario, observation, action, reward,
horizon), the same step budget counted the same way (every environment step, ARS's perturbation
rollouts included: sb3-contrib's ARS counts them), and the same evaluation schedule and seeds.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import time
from dataclasses import asdict
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

import spotbench
from spotbench.envs.config import EnvConfig, parse_scenario, scenario
from spotbench.envs.rollout import evaluate_policy, open_loop_policy, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.train.hyperparams import ALGORITHMS, ARSParams, PPOParams, SACParams, params_for
from spotbench.train.policies import MODEL_FILE, NORMALIZER_FILE, algorithm_class, policy_from_model
from spotbench.train.rundir import RunDir, read_json, write_json

EVAL_SEED_BASE = 1_000_000
"""Evaluation episodes use seeds EVAL_SEED_BASE + i: never a training seed."""
DEFAULT_EVAL_POINTS = 20


def env_config_for(scenario_id: str, horizon: int | None = None) -> EnvConfig:
    """The environment every algorithm trains in for a scenario like 'flat-contact'."""
    try:
        terrain, sensing = parse_scenario(scenario_id)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    overrides: dict[str, Any] = {} if horizon is None else {"horizon": horizon}
    return scenario(terrain, contact_sensing=sensing == "contact", randomize=True, **overrides)


def _make_env(config: EnvConfig) -> SpotMicroEnv:
    return SpotMicroEnv(config=config)


def _vec_env(config: EnvConfig, workers: int = 1) -> VecEnv:
    """`workers` environments, in subprocesses when there is more than one."""
    factories = [partial(_make_env, config)] * workers
    return SubprocVecEnv(factories, start_method="fork") if workers > 1 else DummyVecEnv(factories)


def _normalized_env(config: EnvConfig) -> VecNormalize:
    return VecNormalize(_vec_env(config), norm_obs=True, norm_reward=False)


def versions() -> dict[str, str]:
    import gymnasium
    import pybullet  # noqa: F401
    import sb3_contrib
    import stable_baselines3
    from importlib.metadata import version

    return {
        "python": platform.python_version(),
        "spotbench": spotbench.__version__,
        "numpy": np.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
        "pybullet": version("pybullet"),
    }


def _build(algo: str, params: Any, config: EnvConfig, seed: int, workers: int, tensorboard: Path | None, device: str = "cpu") -> tuple[BaseAlgorithm, VecEnv]:
    common = {"seed": seed, "device": device, "verbose": 0, "tensorboard_log": str(tensorboard) if tensorboard else None}
    if algo == "ars":
        from sb3_contrib import ARS

        p: ARSParams = params
        env: VecEnv = _normalized_env(config) if p.normalize_observations else _vec_env(config)
        model = ARS("LinearPolicy", env, n_delta=p.n_delta, n_top=p.n_top, learning_rate=p.learning_rate, delta_std=p.delta_std, zero_policy=p.zero_policy, **common)
    elif algo == "sac":
        from stable_baselines3 import SAC

        p2: SACParams = params
        env = _vec_env(config)
        model = SAC(
            "MlpPolicy",
            env,
            learning_rate=p2.learning_rate,
            buffer_size=p2.buffer_size,
            learning_starts=p2.learning_starts,
            batch_size=p2.batch_size,
            tau=p2.tau,
            gamma=p2.gamma,
            gradient_steps=p2.gradient_steps,
            ent_coef=f"auto_{p2.initial_entropy_coefficient}",
            policy_kwargs={"net_arch": list(p2.net_arch)},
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
            model.actor.log_std.bias.fill_(float(np.log(p2.initial_action_std)))
    else:
        from stable_baselines3 import PPO

        p3: PPOParams = params
        env = _vec_env(config, workers)
        model = PPO(
            "MlpPolicy",
            env,
            learning_rate=p3.learning_rate,
            n_steps=max(1, p3.rollout_length // workers),
            batch_size=p3.batch_size,
            n_epochs=p3.n_epochs,
            gamma=p3.gamma,
            gae_lambda=p3.gae_lambda,
            clip_range=p3.clip_range,
            policy_kwargs={"net_arch": {"pi": list(p3.net_arch), "vf": list(p3.net_arch)}, "log_std_init": float(np.log(p3.initial_action_std))},
            **common,
        )
    return model, env


def _load(algo: str, run: RunDir, config: EnvConfig, seed: int, workers: int, tensorboard: Path | None, device: str = "cpu") -> tuple[BaseAlgorithm, VecEnv]:
    ckpt = run.checkpoint
    cls = algorithm_class(algo)
    if algo == "ars" and (ckpt / NORMALIZER_FILE).is_file():
        env: VecEnv = VecNormalize.load(str(ckpt / NORMALIZER_FILE), _vec_env(config))
    else:
        env = _vec_env(config, workers if algo == "ppo" else 1)
    try:
        model = cls.load(ckpt / MODEL_FILE, env=env, device=device, tensorboard_log=str(tensorboard) if tensorboard else None)
        if algo == "sac" and (ckpt / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    except (ValueError, OSError, EOFError, KeyError) as exc:
        env.close()
        raise UsageError(f"corrupt checkpoint in {ckpt}: {exc}; rerun with --force to start over") from None
    model.set_random_seed(seed + model.num_timesteps)
    return model, env


class _Trainer(BaseCallback):
    """Evaluates every `eval_every` steps (writing a curve row and a full checkpoint), writes
    SAC's Table 1 snapshots, and drives the progress bar."""

    def __init__(self, run: RunDir, algo: str, eval_env: SpotMicroEnv, seeds: list[int], eval_every: int, baseline: float, rows: list, wall_offset: float, snapshot_every: int | None, bar: Any) -> None:
        super().__init__()
        self.run, self.algo, self.eval_env, self.seeds = run, algo, eval_env, seeds
        self.eval_every, self.baseline, self.rows = eval_every, baseline, rows
        self.wall_offset, self.started = wall_offset, time.perf_counter()
        self.snapshot_every, self.bar = snapshot_every, bar
        last = rows[-1]["env_steps"] if rows else -1
        self.next_eval = 0 if last < 0 else (int(last) // eval_every + 1) * eval_every
        self.next_snapshot = snapshot_every if snapshot_every else None
        self.shown = 0
        self._last_fingerprint: bytes | None = None
        self._last_summary: dict[str, float] = {}

    def wall(self) -> float:
        return self.wall_offset + time.perf_counter() - self.started

    def _normalizer(self) -> VecNormalize | None:
        return self.model.get_vec_normalize_env()

    def _fingerprint(self, normalizer: VecNormalize | None) -> bytes:
        """What the deterministic policy depends on: its weights (and observation filter)."""
        parts = [p.detach().cpu().numpy().tobytes() for p in self.model.policy.parameters()]
        if normalizer is not None:
            parts += [normalizer.obs_rms.mean.tobytes(), normalizer.obs_rms.var.tobytes()]
        return b"".join(parts)

    def evaluate(self) -> None:
        n = int(self.model.num_timesteps)
        normalizer = self._normalizer()
        fingerprint = self._fingerprint(normalizer)
        if fingerprint == self._last_fingerprint:
            # ARS changes its policy once per update: between updates the curve is flat, and
            # re-running the same deterministic episodes would only repeat the last numbers.
            summary = self._last_summary
        else:
            frozen = _frozen_copy(normalizer) if normalizer is not None else None
            summary = summarize(evaluate_policy(self.eval_env, policy_from_model(self.model, frozen), self.seeds))
            self._last_fingerprint, self._last_summary = fingerprint, summary
        self.rows.append(
            {
                "env_steps": n,
                "wall_s": self.wall(),
                "return_mean": summary["return_mean"],
                "return_std": summary["return_std"],
                "distance_mean": summary["distance"],
                "fall_rate": summary["fall_rate"],
                "baseline_return": self.baseline,
            }
        )
        self.run.write_curve(self.rows)

        def save(folder: Path) -> None:
            self.model.save(folder / MODEL_FILE)
            if normalizer is not None:
                normalizer.save(str(folder / NORMALIZER_FILE))
            if self.algo == "sac":
                self.model.save_replay_buffer(folder / "replay_buffer.pkl")

        self.run.save_checkpoint(save, {"env_steps": n, "wall_s": self.wall()})
        if self.bar is not None:
            self.bar.set_postfix_str(f"eval return {summary['return_mean']:.1f} (open loop {self.baseline:.1f})")

    def _on_step(self) -> bool:
        n = int(self.model.num_timesteps)
        if self.bar is not None and n > self.shown:
            self.bar.update(n - self.shown)
            self.shown = n
        if self.next_snapshot is not None and n >= self.next_snapshot:
            self.run.snapshots.mkdir(exist_ok=True)
            self.model.save(self.run.snapshots / f"sac_{n}_steps.zip")
            self.next_snapshot += self.snapshot_every
        if n >= self.next_eval:
            self.evaluate()
            while self.next_eval <= n:
                self.next_eval += self.eval_every
        return True


def _frozen_copy(normalizer: VecNormalize) -> VecNormalize:
    import copy

    venv = normalizer.venv
    normalizer.venv = None  # type: ignore[assignment]
    try:
        frozen = copy.deepcopy(normalizer)
    finally:
        normalizer.venv = venv
    frozen.training = False
    return frozen


def train(
    algo: str,
    scenario_id: str,
    seed: int,
    total_steps: int,
    out_dir: Path,
    *,
    workers: int | None = None,
    eval_every: int | None = None,
    eval_episodes: int = 5,
    horizon: int | None = None,
    hyperparams: dict[str, Any] | None = None,
    resume: bool = False,
    force: bool = False,
    tensorboard: bool = False,
    threads: int = 1,
    device: str = "cpu",
    progress: bool = True,
) -> Path:
    """Train `algo` in `scenario_id` ('flat-contact', 'rough-no-contact', ...) for `total_steps`
    environment steps into `out_dir`, or continue it with `resume`. Returns the run directory."""
    if algo not in ALGORITHMS:
        raise UsageError(f"unknown algorithm {algo!r}: choose one of {', '.join(ALGORITHMS)}")
    if total_steps < 1:
        raise UsageError(f"the step budget must be positive, got {total_steps}")
    if eval_episodes < 1:
        raise UsageError(f"eval episodes must be positive, got {eval_episodes}")
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise UsageError(f"workers must be positive, got {workers}")
    eval_every = eval_every or max(1, total_steps // DEFAULT_EVAL_POINTS)
    if eval_every < 1:
        raise UsageError(f"eval interval must be positive, got {eval_every}")
    config = env_config_for(scenario_id, horizon)
    params = params_for(algo, hyperparams)
    if isinstance(params, ARSParams) and total_steps < _ars_update_cost(params, config):
        raise UsageError(f"ARS needs at least 2 x {params.n_delta} directions x {config.horizon} steps = {_ars_update_cost(params, config)} env steps for one update; the budget is {total_steps}")
    run = RunDir(out_dir)
    state = run.state()
    if state == "finished" and not force:
        if resume:
            return run.path
        raise UsageError(f"{run.path} holds a finished run: use --resume to keep it or --force to retrain")
    if state == "interrupted" and not (resume or force):
        raise UsageError(f"{run.path} holds an interrupted run: use --resume to continue it or --force to start over")
    if force and run.path.exists():
        shutil.rmtree(run.path)
    run.path.mkdir(parents=True, exist_ok=True)

    record = {
        "algo": algo,
        "scenario": scenario_id,
        "seed": seed,
        "total_steps": total_steps,
        "workers": workers,
        "device": device,
        "eval_every": eval_every,
        "eval_seeds": [EVAL_SEED_BASE + i for i in range(eval_episodes)],
        "hyperparams": asdict(params),
        "env": asdict(config),
        "versions": versions(),
    }
    if run.config.is_file():
        previous = read_json(run.config)
        for key in ("algo", "scenario", "seed", "total_steps", "hyperparams", "env", "eval_every", "eval_seeds"):
            if previous.get(key) != json_round_trip(record[key]):
                raise UsageError(f"{run.path} was started with a different {key}: use --force to start over")
    else:
        write_json(run.config, record)
    write_json(run.status, {"state": "running"})

    torch.set_num_threads(threads)
    tb = run.path / "tensorboard" if tensorboard else None
    if tb is not None:
        try:
            import tensorboard as _tb  # noqa: F401
        except ImportError:
            raise UsageError("TensorBoard logs need the tensorboard package: pip install 'spotbench[tensorboard]'") from None
    seeds = record["eval_seeds"]
    eval_env = SpotMicroEnv(config=config)
    try:
        if run.baseline.is_file():
            baseline = read_json(run.baseline)
        else:
            baseline = summarize(evaluate_policy(eval_env, open_loop_policy(), seeds))
            write_json(run.baseline, baseline)
        ckpt = run.checkpoint_state()
        rows = run.curve_rows()
        if ckpt is not None:
            model, env = _load(algo, run, config, seed, workers, tb, device)
            rows = [r for r in rows if r["env_steps"] <= ckpt["env_steps"]]
            run.write_curve(rows)
            wall_offset = float(ckpt["wall_s"])
        else:
            model, env = _build(algo, params, config, seed, workers, tb, device)
            rows, wall_offset = [], 0.0
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=total_steps, initial=int(model.num_timesteps), unit="step", desc=f"{algo} {scenario_id} seed {seed}", dynamic_ncols=True, smoothing=0.05)
        snapshot = params.checkpoint_every if isinstance(params, SACParams) else None
        trainer = _Trainer(run, algo, eval_env, seeds, eval_every, float(baseline["return_mean"]), rows, wall_offset, snapshot, bar)
        trainer.shown = int(model.num_timesteps)
        try:
            remaining = total_steps - int(model.num_timesteps)
            if algo == "ars":
                # Never exceed the budget: sb3-contrib starts an update whenever the step count is
                # below its target, so aim the target one worst-case update (two full rollouts per
                # direction) short of the budget; without this it overshoots by up to an update.
                remaining -= _ars_update_cost(params, config) - 1
            if remaining > 0:
                learn_kwargs: dict[str, Any] = {"total_timesteps": remaining, "callback": trainer, "reset_num_timesteps": False, "tb_log_name": algo}
                async_eval = None
                if algo == "ars" and workers > 1:
                    from sb3_contrib.common.vec_env import AsyncEval

                    worker_env = partial(_normalized_env if params.normalize_observations else _vec_env, config)
                    async_eval = AsyncEval([worker_env] * workers, model.policy, start_method="fork")
                    async_eval.seed(seed)
                    learn_kwargs["async_eval"] = async_eval
                try:
                    model.learn(**learn_kwargs)
                finally:
                    if async_eval is not None:
                        async_eval.close()
            if not rows or rows[-1]["env_steps"] < model.num_timesteps:
                trainer.evaluate()
        finally:
            if bar is not None:
                bar.close()
            env.close()
        model.save(run.path / MODEL_FILE)
        normalizer = model.get_vec_normalize_env()
        if normalizer is not None:
            normalizer.save(str(run.path / NORMALIZER_FILE))
        write_json(run.status, {"state": "finished", "env_steps": int(model.num_timesteps), "wall_s": trainer.wall()})
    finally:
        eval_env.close()
    return run.path


def _ars_update_cost(params: ARSParams, config: EnvConfig) -> int:
    """Most env steps one ARS update can take: +/- rollouts of a full horizon per direction."""
    return 2 * params.n_delta * config.horizon


def json_round_trip(value: Any) -> Any:
    """A value as it reads back from JSON (tuples become lists), for comparing configs."""
    return json.loads(json.dumps(value))
