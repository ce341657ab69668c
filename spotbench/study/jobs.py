"""The units of work of a study, and their execution. Every job is idempotent: a finished run is
never retrained or rewritten, an interrupted one resumes from its checkpoint, an evaluation
already on disk is kept. A lock per output folder keeps two processes off the same job."""

from __future__ import annotations

import fcntl
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spotbench.scenarios import evaluation_conditions, is_steering
from spotbench.sim.config import DEFAULT_ENGINE


@dataclass(frozen=True)
class EvalCondition:
    terrain: str
    sensing: str
    randomize: bool
    episodes: int


@dataclass(frozen=True)
class Job:
    """Train one run (unless `algo` is 'open-loop') and evaluate it in `conditions`."""

    algo: str
    scenario: str
    seed: int
    out_dir: Path
    steps: int
    horizon: int
    eval_every: int
    curve_episodes: int
    workers: int
    conditions: tuple[EvalCondition, ...]
    """Where the finished policy is evaluated, each with its own number of episodes."""
    hyperparams: dict[str, Any] = field(default_factory=dict)
    device: str = "cpu"
    """'cpu', 'cuda' or 'auto', resolved where the job runs (spotbench.train.device)."""
    shareable: bool = False
    """Export the finished run pickle-free and delete its pickles (StudySpec.shareable)."""
    engine: str = DEFAULT_ENGINE
    """The physics engine it trains and is evaluated in (StudySpec.engine)."""
    milestones: tuple[int, ...] = ()
    """Shorter budgets whose policies the run keeps, each evaluated in `conditions` and exported
    like the final one (StudySpec.milestones)."""
    tracking: int = 0
    """Seeds per named command of the final policy's tracking evaluation in its own scenario,
    randomized (spotbench.evaluate.tracking; a steering scenario's); 0: none."""

    @property
    def label(self) -> str:
        return f"{self.algo} {self.scenario}" + ("" if self.algo == "open-loop" else f" seed {self.seed}")

    @property
    def cpus(self) -> int:
        return cores_used(self.algo, self.workers)

    @property
    def gpus(self) -> int:
        """A whole GPU for a training run asked to use CUDA; none otherwise ('auto' asks for none,
        so a scheduler never reserves a GPU that the run might not use)."""
        return 1 if self.device == "cuda" and self.algo != "open-loop" else 0


def cores_used(algo: str, workers: int) -> int:
    """Cores a job of `algo` with `workers` keeps busy: ARS and PPO run `workers` environment
    processes; SAC collects with one environment on one torch thread; the open-loop gait is one
    rollout. What the plan schedules by, and what the report counts a run's core-hours by."""
    return workers if algo in ("ars", "ppo") else 1


def conditions_for(scenario: str, episodes_on: Callable[[str], int]) -> tuple[EvalCondition, ...]:
    """Own scenario randomized and nominal, and the other terrain randomized (Figure 5), each
    with episodes_on(its terrain) episodes. None for a steering scenario: its policies are judged
    by how they track commands (Job.tracking), not by eq. 5's return under random commands."""
    if is_steering(scenario):
        return ()
    return tuple(
        EvalCondition(c.terrain, c.sensing, c.randomize, episodes_on(c.terrain))
        for c in evaluation_conditions(scenario)
    )


def tracking_for(scenario: str, seeds: int | None = None) -> int:
    """Held-out seeds per named command of a job's tracking evaluation: `seeds` (the study's
    StudySpec.tracking_seeds; TRACKING_SEEDS when not given) for a steering scenario, none otherwise."""
    from spotbench.steering import TRACKING_SEEDS

    if not is_steering(scenario):
        return 0
    return TRACKING_SEEDS if seeds is None else seeds


@contextmanager
def _locked(folder: Path) -> Iterator[None]:
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def is_done(job: Job) -> bool:
    """Whether everything the job writes is already on disk (a finished run is never reopened);
    for a shareable job, its export too."""
    from spotbench.evaluate.evaluator import eval_path
    from spotbench.study.share import is_exported
    from spotbench.train.rundir import RunDir

    trained = job.algo == "open-loop" or RunDir(job.out_dir).state() == "finished"
    policies = [job.out_dir, *milestone_runs(job)] if trained else [job.out_dir]
    evaluated = all(
        eval_path(folder, c.terrain, c.sensing, c.randomize).is_file() for folder in policies for c in job.conditions
    )
    if job.tracking:
        from spotbench.steering import tracking_path  # not evaluate.tracking: a dry run loads no simulator

        evaluated = evaluated and all(tracking_path(folder, job.scenario).is_file() for folder in policies)
    shared = not job.shareable or job.algo == "open-loop" or all(is_exported(folder) for folder in policies)
    return trained and evaluated and shared


def milestone_runs(job: Job) -> list[Path]:
    """The run directories of the job's milestones that its run kept (a run resumed past a
    milestone it had not saved goes on without it: spotbench.train.milestones)."""
    from spotbench.train.milestones import milestone_dir
    from spotbench.train.rundir import RunDir

    folders = [milestone_dir(job.out_dir, m) for m in job.milestones]
    return [folder for folder in folders if RunDir(folder).state() == "finished"]


def _remove_partial_writes(folder: Path) -> None:
    """Temporary files of an attempt that was killed mid-write (atomic writes go through
    `.NAME.PID.tmp`); under the folder's lock no other attempt is writing them."""
    import shutil

    for path in sorted(folder.rglob(".*.tmp"), reverse=True):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def execute_job(job: Job) -> str:
    """Run a job to completion, skipping whatever is already done; returns a one-line summary."""
    from spotbench.study.share import bulk, prune

    if is_done(job):
        if job.shareable and job.algo != "open-loop":
            for folder in [job.out_dir, *milestone_runs(job)]:
                if bulk(folder):
                    with _locked(job.out_dir):  # killed between its export and its pruning
                        prune(folder)
        return f"{job.label}: already done -> {job.out_dir}"
    import torch

    from spotbench.evaluate.evaluator import eval_path, evaluate_open_loop, evaluate_run
    from spotbench.train.device import resolve_device

    device = resolve_device(job.device)
    torch.set_num_threads(1)
    notes = []
    with _locked(job.out_dir):
        _remove_partial_writes(job.out_dir)
        if job.algo == "open-loop":
            _record_open_loop(job)
        else:
            notes += _train(job, device)
        policies = [job.out_dir] if job.algo == "open-loop" else [job.out_dir, *milestone_runs(job)]
        for folder in policies:
            for c in job.conditions:
                if eval_path(folder, c.terrain, c.sensing, c.randomize).is_file():
                    continue
                if job.algo == "open-loop":
                    evaluate_open_loop(folder, c.terrain, c.sensing, c.randomize, c.episodes, job.horizon, job.engine)
                else:
                    evaluate_run(folder, c.episodes, c.terrain, c.sensing, c.randomize, job.engine)
        if job.tracking:
            _track(job, policies)
        if job.algo != "open-loop" and len(policies) - 1 < len(job.milestones):
            notes.append(f"{len(job.milestones) - len(policies) + 1} milestone(s) not kept: resumed past them")
        if job.shareable and job.algo != "open-loop":
            from spotbench.study.share import share_run

            for folder in policies:
                share_run(folder, "/".join(folder.relative_to(job.out_dir.parents[3]).parts))
            notes.append("exported, pickles deleted")
    return f"{job.label}: done -> {job.out_dir}" + "".join(f" ({note})" for note in notes)


def _track(job: Job, policies: list[Path]) -> None:
    """The tracking evaluation of each policy of the job (the commanded gait for the open-loop
    reference) that is not on disk yet."""
    from spotbench.evaluate.tracking import track_open_loop, track_run, tracking_path

    for folder in policies:
        if tracking_path(folder, job.scenario).is_file():
            continue
        if job.algo == "open-loop":
            track_open_loop(folder, job.scenario, job.horizon, job.engine, job.tracking)
        else:
            track_run(folder, job.tracking)


def _train(job: Job, device: str) -> list[str]:
    """Train (or continue) the job's run. An interrupted run continues from its checkpoint only
    when it has one and was started by code with the same fingerprint; otherwise it starts again
    from nothing, so that its config.json says what trained it. A finished run is left alone."""
    from spotbench.fileio import read_json
    from spotbench.train.rundir import RunDir
    from spotbench.train.runner import run_training
    from spotbench.train.spec import TrainSpec, json_round_trip

    spec = TrainSpec.create(
        job.algo,
        job.scenario,
        job.seed,
        job.steps,
        workers=job.workers,
        eval_every=job.eval_every,
        eval_episodes=job.curve_episodes,
        horizon=job.horizon,
        hyperparams=job.hyperparams,
        env_overrides={"engine": job.engine},
        device=device,
        milestones=job.milestones,
    )
    run = RunDir(job.out_dir)
    notes = []
    if run.state() == "interrupted" and (run.config.is_file() or run.status.is_file()):
        reason = None
        if run.checkpoint_state() is None:
            reason = "no checkpoint"
        elif not run.config.is_file():
            reason = "no config.json"
        else:
            previous = read_json(run.config, what="a run's config.json")
            if not isinstance(previous, dict) or previous.get("fingerprint") != json_round_trip(
                spec.record()["fingerprint"]
            ):
                reason = "its checkpoint is of code with another fingerprint"
        if reason is not None:
            _clear(run.path)
            notes.append(f"interrupted run started again: {reason}")
    run_training(spec, job.out_dir, resume=True, progress=False)
    return notes


def _clear(folder: Path) -> None:
    """Everything in the folder but its lock file (held by this process)."""
    import shutil

    for path in folder.iterdir():
        if path.name == ".lock":
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _record_open_loop(job: Job) -> None:
    """The open-loop reference's config.json: its scenario, commit and env fingerprint, written
    once (the evaluations beside it were made by that code)."""
    from dataclasses import asdict

    from spotbench.envs.config import env_config_for
    from spotbench.fileio import write_json
    from spotbench.train.fingerprint import environment_provenance

    path = job.out_dir / "config.json"
    if path.is_file():
        return
    config = env_config_for(job.scenario, job.horizon, engine=job.engine)
    write_json(
        path, {"algo": "open-loop", "scenario": job.scenario, "env": asdict(config), **environment_provenance(config)}
    )
