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


def plan(spec: StudySpec, study_dir: Path) -> list[Job]:
    """Open-loop references first (cheap), then the runs, largest cost last-in-first-out free."""
    cores = os.cpu_count() or 1
    workers = spec.workers or cores
    eval_every = max(1, spec.steps // spec.eval_points)
    jobs = [
        Job("open-loop", sc, 0, open_loop_dir(study_dir, sc), 0, spec.horizon, eval_every, spec.curve_episodes, spec.final_episodes, 1, conditions_for(sc))
        for sc in spec.scenarios
    ]
    for seed in range(spec.seeds):
        for sc in spec.scenarios:
            for algo in spec.algos:
                jobs.append(
                    Job(algo, sc, seed, run_dir(study_dir, algo, sc, seed), spec.steps, spec.horizon, eval_every, spec.curve_episodes, spec.final_episodes, workers, conditions_for(sc), dict(spec.hyperparams.get(algo, {})))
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


def run_study(spec: StudySpec, study_dir: Path, executor: Executor | None = None, progress: bool = True) -> Path:
    """Run (or continue) a study. A study directory keeps its first spec: rerunning it with a
    different grid or budget is refused rather than mixing results."""
    study_dir = Path(study_dir)
    record = spec.as_dict()
    spec_path = study_dir / "study.json"
    if spec_path.is_file():
        previous = load_spec(study_dir)
        if json.loads(json.dumps(record)) != previous:
            changed = sorted(k for k in record if json.loads(json.dumps(record[k])) != previous.get(k))
            raise UsageError(f"{study_dir} holds a study with a different spec ({', '.join(changed)}): use another --out")
    else:
        write_json(spec_path, record)
    jobs = plan(spec, study_dir)
    cores = os.cpu_count() or 1
    workers = spec.workers or cores
    executor = executor or LocalExecutor(max(1, cores // workers))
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
