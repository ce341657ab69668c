"""Run a study: plan its jobs from a spec, record the spec, execute, show progress. The layout of
a study directory is in study/layout.py."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from spotbench.errors import UsageError
from spotbench.fileio import write_json
from spotbench.study.executor import Executor, LocalExecutor
from spotbench.study.jobs import Job, conditions_for
from spotbench.study.layout import SPEC_FILE, load_spec, open_loop_dir, record_session, run_dir, wall_times
from spotbench.study.spec import StudySpec


def plan(spec: StudySpec, study_dir: Path, device: str = "cpu") -> list[Job]:
    """Open-loop references first (cheap), then the runs, largest cost last-in-first-out free."""
    workers = spec.workers or os.cpu_count() or 1
    eval_every = max(1, spec.steps // spec.eval_points)
    jobs = [
        Job(
            "open-loop",
            sc,
            0,
            open_loop_dir(study_dir, sc),
            0,
            spec.horizon,
            eval_every,
            spec.curve_episodes,
            spec.final_episodes,
            1,
            conditions_for(sc),
        )
        for sc in spec.scenarios
    ]
    for seed in range(spec.seeds):
        for sc in spec.scenarios:
            for algo in spec.algos:
                jobs.append(
                    Job(
                        algo,
                        sc,
                        seed,
                        run_dir(study_dir, algo, sc, seed),
                        spec.steps,
                        spec.horizon,
                        eval_every,
                        spec.curve_episodes,
                        spec.final_episodes,
                        workers,
                        conditions_for(sc),
                        dict(spec.hyperparams.get(algo, {})),
                        device,
                    )
                )
    return jobs


def local_parallel(spec: StudySpec) -> int:
    """Jobs the local process pool runs at once: as many runs of `workers` cores as fit here."""
    cores = os.cpu_count() or 1
    return max(1, cores // (spec.workers or cores))


def check_spec(spec: StudySpec, study_dir: Path) -> bool:
    """Whether `study_dir` already holds this study; refuses a file, a corrupt timing.json, or a
    study with a different spec (rerunning with another grid or budget would mix results)."""
    study_dir = Path(study_dir)
    if study_dir.exists() and not study_dir.is_dir():
        raise UsageError(f"{study_dir} is a file, not a study directory")
    wall_times(study_dir)  # a corrupt timing.json stops the study now, not after its last job
    if not (study_dir / SPEC_FILE).is_file():
        return False
    record, previous = json.loads(json.dumps(spec.as_dict())), json.loads(json.dumps(load_spec(study_dir).as_dict()))
    if record != previous:
        changed = sorted(k for k in record if record[k] != previous.get(k))
        raise UsageError(f"{study_dir} holds a study with a different spec ({', '.join(changed)}): use another --out")
    return True


def run_study(
    spec: StudySpec, study_dir: Path, executor: Executor | None = None, progress: bool = True, device: str = "cpu"
) -> Path:
    """Run (or continue) a study, every run on `device`. A study directory keeps its first spec."""
    study_dir = Path(study_dir)
    if not check_spec(spec, study_dir):
        write_json(study_dir / SPEC_FILE, spec.as_dict())
    jobs = plan(spec, study_dir, device)
    cores = os.cpu_count() or 1
    executor = executor or LocalExecutor(local_parallel(spec))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="job", desc=f"study {spec.preset}", dynamic_ncols=True)
    start = time.time()

    def on_done(job: Job, message: str) -> None:
        if bar is not None:
            bar.write(message)
            bar.update(1)

    try:
        executor.run(jobs, on_done)
    finally:
        if bar is not None:
            bar.close()
    record_session(study_dir, time.time() - start, cores)
    return study_dir
