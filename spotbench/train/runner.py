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
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

import spotbench
from spotbench.envs.config import EnvConfig, env_config_for
from spotbench.envs.rollout import evaluate_policy, open_loop_policy, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.fileio import read_json, write_json
from spotbench.seeds import LEARNING_CURVE
from spotbench.seeds import block as seeds_block
from spotbench.train.fingerprint import provenance
from spotbench.train.hyperparams import ALGORITHMS, ARSParams, PPOParams, SACParams, params_for
from spotbench.train.policies import MODEL_FILE, NORMALIZER_FILE, algorithm_class, policy_from_model
from spotbench.train.rundir import RunDir

DEFAULT_EVAL_POINTS = 20


def _make_env(config: EnvConfig) -> SpotMicroEnv:
    return SpotMicroEnv(config=config)


def _vec_env(config: EnvConfig, workers: int = 1) -> VecEnv:
    """`workers` environments, in subprocesses when there is more than one."""
    factories = [partial(_make_env, config)] * workers
    return SubprocVecEnv(factories, start_method="fork") if workers > 1 else DummyVecEnv(factories)


def _training_env(params: Any, config: EnvConfig, workers: int) -> VecEnv:
    """The environments an algorithm collects from, wrapped in its normalization."""
    norm_reward = bool(getattr(params, "normalize_rewards", False))
    if params.normalize_observations or norm_reward:
        return VecNormalize(
            _vec_env(config, workers),
            norm_obs=params.normalize_observations,
            norm_reward=norm_reward,
            gamma=getattr(params, "gamma", 0.99),
        )
    return _vec_env(config, workers)


def versions() -> dict[str, str]:
    from importlib.metadata import version

    import gymnasium
    import sb3_contrib
    import stable_baselines3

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


def _build(spec: TrainSpec, config: EnvConfig, tensorboard: Path | None) -> tuple[BaseAlgorithm, VecEnv]:
    env = _training_env(spec.params, config, _collector_count(spec))
    return _BUILDERS[spec.algo](spec.params, env, _sb3_common(spec, tensorboard)), env


def _load(spec: TrainSpec, run: RunDir, config: EnvConfig, tensorboard: Path | None) -> tuple[BaseAlgorithm, VecEnv]:
    algo, seed = spec.algo, spec.seed
    ckpt = run.checkpoint
    cls = algorithm_class(algo)
    n_envs = _collector_count(spec)
    if (ckpt / NORMALIZER_FILE).is_file():
        env: VecEnv = VecNormalize.load(str(ckpt / NORMALIZER_FILE), _vec_env(config, n_envs))
    else:
        env = _vec_env(config, n_envs)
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


class LearningCurve(BaseCallback):
    """Every `eval_every` steps: evaluate the deterministic policy (a curve row) and write a full
    checkpoint; drives the progress bar between."""

    def __init__(
        self,
        run: RunDir,
        algo: str,
        eval_env: SpotMicroEnv,
        seeds: list[int],
        eval_every: int,
        baseline: float,
        rows: list,
        wall_offset: float,
        bar: Any,
    ) -> None:
        super().__init__()
        self.run, self.algo, self.eval_env, self.seeds = run, algo, eval_env, seeds
        self.eval_every, self.baseline, self.rows = eval_every, baseline, rows
        self.wall_offset, self.started = wall_offset, time.perf_counter()
        self.bar = bar
        last = rows[-1]["env_steps"] if rows else -1
        self.next_eval = 0 if last < 0 else (int(last) // eval_every + 1) * eval_every
        self.shown = 0
        self._last_fingerprint: bytes | None = None
        self._last_summary: dict[str, float] = {}

    def wall(self) -> float:
        return self.wall_offset + time.perf_counter() - self.started

    def _fingerprint(self, normalizer: VecNormalize | None) -> bytes:
        """What the deterministic policy depends on: its weights (and observation filter)."""
        parts = [p.detach().cpu().numpy().tobytes() for p in self.model.policy.parameters()]
        if normalizer is not None:
            parts += [normalizer.obs_rms.mean.tobytes(), normalizer.obs_rms.var.tobytes()]
        return b"".join(parts)

    def evaluate(self) -> None:
        n = int(self.model.num_timesteps)
        normalizer = self.model.get_vec_normalize_env()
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
        if isinstance(params, ARSParams) and total_steps < _ars_update_cost(params, config):
            raise UsageError(
                f"ARS needs at least 2 x {params.n_delta} directions x {config.horizon} steps = "
                f"{_ars_update_cost(params, config)} env steps for one update; the budget is {total_steps}"
            )
        return cls(
            algo, scenario_id, seed, total_steps, params, config, workers, eval_every, eval_episodes, threads, device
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
            "versions": versions(),
            **provenance(self.algo, self.params, self.config),  # commit and fingerprint (train/fingerprint.py)
        }


RESUME_KEYS = ("algo", "scenario", "seed", "total_steps", "hyperparams", "env", "eval_every", "eval_seeds")
"""What must be identical for a run directory to be continued or accepted as finished."""


def _prepare(spec: TrainSpec, run: RunDir, resume: bool, force: bool) -> None:
    """Refuse, keep or clear the run directory, before anything in it changes: a run started with
    another spec is refused even when it is finished."""
    state = run.state()
    if run.config.is_file() and not force and state != "new":
        previous = read_json(run.config, keys=RESUME_KEYS, what="a run's config.json")
        record = json_round_trip(spec.record())
        for key in RESUME_KEYS:
            if previous.get(key) != record[key]:
                raise UsageError(
                    f"{run.path} was started with a different {key}: use another --out, or --force to start over"
                )
    if state == "finished" and not force and not resume:
        raise UsageError(f"{run.path} holds a finished run: use --resume to keep it or --force to retrain")
    if state == "interrupted" and not (resume or force):
        raise UsageError(f"{run.path} holds an interrupted run: use --resume to continue it or --force to start over")


def train(
    algo: str,
    scenario_id: str,
    seed: int,
    total_steps: int,
    out_dir: Path,
    *,
    resume: bool = False,
    force: bool = False,
    tensorboard: bool = False,
    progress: bool = True,
    **options: Any,
) -> Path:
    """Train `algo` in `scenario_id` ('flat-contact', 'rough-no-contact', ...) for `total_steps`
    environment steps into `out_dir`, or continue it with `resume`. `options` are
    TrainSpec.create's keywords (workers, eval_every, eval_episodes, horizon, hyperparams,
    env_overrides, threads, device). Returns the run directory."""
    spec = TrainSpec.create(algo, scenario_id, seed, total_steps, **options)
    return run_training(spec, Path(out_dir), resume=resume, force=force, tensorboard=tensorboard, progress=progress)


def run_training(
    spec: TrainSpec,
    out_dir: Path,
    *,
    resume: bool = False,
    force: bool = False,
    tensorboard: bool = False,
    progress: bool = True,
) -> Path:
    """Validate the directory, then prepare, learn and finalize one run."""
    run = RunDir(out_dir)
    _prepare(spec, run, resume, force)
    if run.state() == "finished" and not force:
        return run.path
    tb = run.path / "tensorboard" if tensorboard else None
    if tb is not None:
        try:
            import tensorboard as _tb  # noqa: F401
        except ImportError:
            raise UsageError(
                "TensorBoard logs need the tensorboard package: pip install 'spotbench[tensorboard]'"
            ) from None
    if force and run.path.exists():
        shutil.rmtree(run.path)
    run.path.mkdir(parents=True, exist_ok=True)
    if not run.config.is_file():
        write_json(run.config, spec.record())
    write_json(run.status, {"state": "running"})
    torch.set_num_threads(spec.threads)
    eval_env = SpotMicroEnv(config=spec.config)
    try:
        model, curve = _learn(spec, run, eval_env, tb, progress)
        _finalize(run, model, curve)
    finally:
        eval_env.close()
    return run.path


def _learn(
    spec: TrainSpec, run: RunDir, eval_env: SpotMicroEnv, tb: Path | None, progress: bool
) -> tuple[BaseAlgorithm, LearningCurve]:
    """Build or reload the model and learn up to the budget, evaluating on the way."""
    if run.baseline.is_file():
        baseline = read_json(run.baseline, keys=("return_mean",), what="a run's open-loop baseline")
    else:
        baseline = summarize(evaluate_policy(eval_env, open_loop_policy(), spec.eval_seeds))
        write_json(run.baseline, baseline)
    ckpt = run.checkpoint_state()
    rows = run.curve_rows()
    if ckpt is not None:
        model, env = _load(spec, run, spec.config, tb)
        rows = [r for r in rows if r["env_steps"] <= ckpt["env_steps"]]
        run.write_curve(rows)
        wall_offset = float(ckpt["wall_s"])
    else:
        model, env = _build(spec, spec.config, tb)
        rows, wall_offset = [], 0.0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=spec.total_steps,
            initial=int(model.num_timesteps),
            unit="step",
            desc=f"{spec.algo} {spec.scenario} seed {spec.seed}",
            dynamic_ncols=True,
            smoothing=0.05,
        )
    curve = LearningCurve(
        run,
        spec.algo,
        eval_env,
        spec.eval_seeds,
        spec.eval_every,
        float(baseline["return_mean"]),
        rows,
        wall_offset,
        bar,
    )
    curve.shown = int(model.num_timesteps)
    callbacks: list[BaseCallback] = [curve]
    if isinstance(spec.params, SACParams):  # Table 1's model snapshots
        callbacks.append(
            CheckpointCallback(save_freq=spec.params.checkpoint_every, save_path=str(run.snapshots), name_prefix="sac")
        )
    try:
        remaining = spec.total_steps - int(model.num_timesteps)
        if isinstance(spec.params, ARSParams):
            # Never exceed the budget: sb3-contrib starts an update whenever the step count is
            # below its target, so aim the target one worst-case update (two full rollouts per
            # direction) short of the budget; without this it overshoots by up to an update.
            remaining -= _ars_update_cost(spec.params, spec.config) - 1
        if remaining > 0:
            learn_kwargs: dict[str, Any] = {
                "total_timesteps": remaining,
                "callback": CallbackList(callbacks),
                "reset_num_timesteps": False,
                "tb_log_name": spec.algo,
            }
            async_eval = None
            if spec.algo == "ars" and spec.workers > 1:
                from sb3_contrib.common.vec_env import AsyncEval

                worker_env = partial(_training_env, spec.params, spec.config, 1)
                async_eval = AsyncEval([worker_env] * spec.workers, model.policy, start_method="fork")
                async_eval.seed(spec.seed)
                learn_kwargs["async_eval"] = async_eval
            try:
                model.learn(**learn_kwargs)
            finally:
                if async_eval is not None:
                    async_eval.close()
        if not curve.rows or curve.rows[-1]["env_steps"] < model.num_timesteps:
            curve.evaluate()
    finally:
        if bar is not None:
            bar.close()
        env.close()
    return model, curve


def _finalize(run: RunDir, model: BaseAlgorithm, curve: LearningCurve) -> None:
    """The final model (and observation filter) beside the checkpoint, then status finished."""
    model.save(run.path / MODEL_FILE)
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        normalizer.save(str(run.path / NORMALIZER_FILE))
    write_json(run.status, {"state": "finished", "env_steps": int(model.num_timesteps), "wall_s": curve.wall()})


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


def _ars_update_cost(params: ARSParams, config: EnvConfig) -> int:
    """Most env steps one ARS update can take: +/- rollouts of a full horizon per direction."""
    return 2 * params.n_delta * config.horizon


def json_round_trip(value: Any) -> Any:
    """A value as it reads back from JSON (tuples become lists), for comparing configs."""
    return json.loads(json.dumps(value))
