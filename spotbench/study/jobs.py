"""The units of work of a study, and their execution. Every job is idempotent: a finished run is
never retrained or rewritten, an interrupted one resumes from its checkpoint, an evaluation
already on disk is kept. A lock per output folder keeps two processes off the same job."""

from __future__ import annotations

import fcntl
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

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

    @property
    def label(self) -> str:
        return f"{self.algo} {self.scenario}" + ("" if self.algo == "open-loop" else f" seed {self.seed}")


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


def execute_job(job: Job) -> str:
    """Run a job to completion, skipping whatever is already done; returns a one-line summary."""
    import torch

    from spotbench.evaluate.evaluator import eval_path, evaluate_open_loop, evaluate_run
    from spotbench.train.runner import train

    torch.set_num_threads(1)
    with _locked(job.out_dir):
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
