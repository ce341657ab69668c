"""The units of work of a study, and their execution. Every job is idempotent: a finished run is
never retrained or rewritten, an interrupted one resumes from its checkpoint, an evaluation
already on disk is kept. A lock per output folder keeps two processes off the same job."""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spotbench.scenarios import evaluation_conditions


@dataclass(frozen=True)
class EvalCondition:
    terrain: str
    sensing: str
    randomize: bool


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
    final_episodes: int
    workers: int
    conditions: tuple[EvalCondition, ...]
    hyperparams: dict[str, Any] = field(default_factory=dict)
    device: str = "cpu"
    """'cpu', 'cuda' or 'auto', resolved where the job runs (spotbench.train.device)."""

    @property
    def label(self) -> str:
        return f"{self.algo} {self.scenario}" + ("" if self.algo == "open-loop" else f" seed {self.seed}")

    @property
    def cpus(self) -> int:
        """Cores the job keeps busy: ARS and PPO run `workers` environment processes; SAC
        collects with one environment on one torch thread; the open-loop gait is one rollout."""
        return self.workers if self.algo in ("ars", "ppo") else 1

    @property
    def gpus(self) -> int:
        """A whole GPU for a training run asked to use CUDA; none otherwise ('auto' asks for none,
        so a scheduler never reserves a GPU that the run might not use)."""
        return 1 if self.device == "cuda" and self.algo != "open-loop" else 0


def conditions_for(scenario: str) -> tuple[EvalCondition, ...]:
    """Own scenario randomized and nominal, and the other terrain randomized (Figure 5)."""
    return tuple(EvalCondition(*condition) for condition in evaluation_conditions(scenario))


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
    """Whether everything the job writes is already on disk (a finished run is never reopened)."""
    from spotbench.evaluate.evaluator import eval_path
    from spotbench.train.rundir import RunDir

    trained = job.algo == "open-loop" or RunDir(job.out_dir).state() == "finished"
    return trained and all(eval_path(job.out_dir, c.terrain, c.sensing, c.randomize).is_file() for c in job.conditions)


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
    if is_done(job):
        return f"{job.label}: already done -> {job.out_dir}"
    import torch

    from spotbench.evaluate.evaluator import eval_path, evaluate_open_loop, evaluate_run
    from spotbench.train.device import resolve_device
    from spotbench.train.runner import train

    device = resolve_device(job.device)
    torch.set_num_threads(1)
    with _locked(job.out_dir):
        _remove_partial_writes(job.out_dir)
        if job.algo != "open-loop":
            train(
                job.algo,
                job.scenario,
                job.seed,
                job.steps,
                job.out_dir,
                workers=job.workers,
                eval_every=job.eval_every,
                eval_episodes=job.curve_episodes,
                horizon=job.horizon,
                hyperparams=job.hyperparams,
                resume=True,
                device=device,
                progress=False,
            )
        for c in job.conditions:
            if eval_path(job.out_dir, c.terrain, c.sensing, c.randomize).is_file():
                continue
            if job.algo == "open-loop":
                evaluate_open_loop(job.out_dir, c.terrain, c.sensing, c.randomize, job.final_episodes, job.horizon)
            else:
                evaluate_run(job.out_dir, job.final_episodes, c.terrain, c.sensing, c.randomize)
    return f"{job.label}: done -> {job.out_dir}"
