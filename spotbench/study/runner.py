"""Run a study: plan its jobs from a spec, record the spec, execute, show progress.

Layout of a study directory:
    study.json                          the spec (what ran, with which budgets)
    runs/<algo>/<scenario>/seed<k>/     one training run each, with its eval/ files
    open-loop/<scenario>/eval/          the reference gait, evaluated the same way
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from spotbench.errors import UsageError
from spotbench.study.executor import Executor, LocalExecutor
from spotbench.study.jobs import Job, conditions_for
from spotbench.study.spec import StudySpec
from spotbench.train.rundir import write_json


def run_dir(study_dir: Path, algo: str, scenario: str, seed: int) -> Path:
    return Path(study_dir) / "runs" / algo / scenario / f"seed{seed}"


def open_loop_dir(study_dir: Path, scenario: str) -> Path:
    return Path(study_dir) / "open-loop" / scenario


def plan(spec: StudySpec, study_dir: Path, device: str = "cpu") -> list[Job]:
    """Open-loop references first (cheap), then the runs, largest cost last-in-first-out free."""
    workers = spec.workers or os.cpu_count() or 1
    eval_every = max(1, spec.steps // spec.eval_points)
    jobs = [
        Job("open-loop", sc, 0, open_loop_dir(study_dir, sc), 0, spec.horizon, eval_every, spec.curve_episodes, spec.final_episodes, 1, conditions_for(sc))
        for sc in spec.scenarios
    ]
    for seed in range(spec.seeds):
        for sc in spec.scenarios:
            for algo in spec.algos:
                jobs.append(
                    Job(algo, sc, seed, run_dir(study_dir, algo, sc, seed), spec.steps, spec.horizon, eval_every, spec.curve_episodes, spec.final_episodes, workers, conditions_for(sc), dict(spec.hyperparams.get(algo, {})), device)
                )
    return jobs


def load_spec(study_dir: Path) -> dict:
    path = Path(study_dir) / "study.json"
    if not path.is_file():
        raise UsageError(f"{study_dir} is not a study directory (no study.json)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise UsageError(f"corrupt {path}: {exc}") from None


def local_parallel(spec: StudySpec) -> int:
    """Jobs the local process pool runs at once: as many runs of `workers` cores as fit here."""
    cores = os.cpu_count() or 1
    return max(1, cores // (spec.workers or cores))


def check_spec(spec: StudySpec, study_dir: Path) -> bool:
    """Whether `study_dir` already holds this study; refuses one that holds a different spec
    (rerunning with a different grid or budget would mix results)."""
    record = spec.as_dict()
    if not (Path(study_dir) / "study.json").is_file():
        return False
    previous = load_spec(study_dir)
    if json.loads(json.dumps(record)) != previous:
        changed = sorted(k for k in record if json.loads(json.dumps(record[k])) != previous.get(k))
        raise UsageError(f"{study_dir} holds a study with a different spec ({', '.join(changed)}): use another --out")
    return True


def run_study(spec: StudySpec, study_dir: Path, executor: Executor | None = None, progress: bool = True, device: str = "cpu") -> Path:
    """Run (or continue) a study, every run on `device`. A study directory keeps its first spec."""
    study_dir = Path(study_dir)
    if not check_spec(spec, study_dir):
        write_json(study_dir / "study.json", spec.as_dict())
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
    timing_path = study_dir / "timing.json"
    timings = json.loads(timing_path.read_text()) if timing_path.is_file() else {"sessions": []}
    timings["sessions"].append({"wall_s": time.time() - start, "cores": cores})
    write_json(timing_path, timings)
    return study_dir
