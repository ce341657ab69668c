"""One entry point, prepare -> learn -> finalize, that trains ARS, SAC or PPO under identical conditions.

Identical conditions: the same environment configuration (scenario, observation, action, reward,
horizon), the same step budget counted the same way (every environment step, ARS's perturbation
rollouts included: sb3-contrib's ARS counts them), and the same evaluation schedule and seeds.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict
from functools import partial
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

from spotbench.envs.config import EnvConfig
from spotbench.envs.rollout import evaluate_policy, open_loop_policy, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.fileio import read_json, write_json
from spotbench.machine import cpu_record
from spotbench.train.builders import build, load_checkpoint, training_env
from spotbench.train.curve import LearningCurve
from spotbench.train.hyperparams import ARSParams, SACParams
from spotbench.train.milestones import MilestoneSaver
from spotbench.train.policies import save_policy
from spotbench.train.rundir import RunDir
from spotbench.train.spec import RESUME_KEYS, TrainSpec, ars_update_cost, json_round_trip


def with_new_fields(previous: Any) -> Any:
    """A config.json's env as recorded before the env gained some field (the engine, the stress
    perturbations), with each such field at its default. A field is only ever added off by
    default and bit-identical then (the env fingerprint checks that), so such a run is the run
    the current code would make, and may resume; a field the run did record is compared as
    recorded."""
    return _filled(previous, json_round_trip(asdict(EnvConfig())))


def _filled(previous: Any, defaults: Any) -> Any:
    if not isinstance(previous, dict) or not isinstance(defaults, dict):
        return previous
    added = {key: value for key, value in defaults.items() if key not in previous}
    return {**{key: _filled(value, defaults.get(key)) for key, value in previous.items()}, **added}


def _prepare(spec: TrainSpec, run: RunDir, resume: bool, force: bool) -> None:
    """Refuse, keep or clear the run directory, before anything in it changes: a run started with
    another spec is refused even when it is finished."""
    state = run.state()
    if run.config.is_file() and not force and state != "new":
        previous = read_json(run.config, keys=RESUME_KEYS, what="a run's config.json")
        record = json_round_trip(spec.record())
        previous["env"] = with_new_fields(previous.get("env"))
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
        model, env = load_checkpoint(spec, run, spec.config, tb)
        rows = [r for r in rows if r["env_steps"] <= ckpt["env_steps"]]
        run.write_curve(rows)
        wall_offset = float(ckpt["wall_s"])
    else:
        model, env = build(spec, spec.config, tb)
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
    if spec.milestones:
        callbacks.append(MilestoneSaver(spec, run, curve))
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
            remaining -= ars_update_cost(spec.params, spec.config) - 1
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

                worker_env = partial(training_env, spec.params, spec.config, 1)
                async_eval = AsyncEval([worker_env] * spec.workers, model.policy, start_method="fork")
                async_eval.seed(spec.seed)
                normalizer = model.get_vec_normalize_env()
                if normalizer is not None and model.num_timesteps > 0:
                    # Resumed: the new workers' observation filters start from the checkpoint's, as
                    # sb3-contrib leaves them after every update (its count bookkeeping, old_count,
                    # assumes so); fresh ones made the combined variance negative (NaN actions).
                    async_eval.sync_obs_rms(normalizer.obs_rms.copy())
                    model.old_count = normalizer.obs_rms.count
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
    """The final model (and observation filter) beside the checkpoint, then status finished with
    the run's wall time and this CPU (the report's cost section reads both)."""
    save_policy(model, run.path)
    status = {"state": "finished", "env_steps": int(model.num_timesteps), "wall_s": curve.wall(), "cpu": cpu_record()}
    write_json(run.status, status)
