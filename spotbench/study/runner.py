"""Run a study: plan its jobs from a spec, record the spec, execute, show progress. The layout of
a study directory is in study/layout.py."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from spotbench.errors import UsageError
from spotbench.fileio import write_json
from spotbench.scenarios import parse_scenario
from spotbench.study.deadline import Deadline, deadline_in
from spotbench.study.estimate import duration
from spotbench.study.executor import Executor, LocalExecutor
from spotbench.study.jobs import Job, conditions_for, is_done, tracking_for
from spotbench.study.layout import SPEC_FILE, load_spec, open_loop_dir, record_session, run_dir, sessions
from spotbench.study.share import write_gitignore
from spotbench.study.spec import StudySpec

STOP_AFTER_LOCAL_ONLY = "--stop-after works with the local executor only (a cluster's jobs outlive this process)"
PARALLEL_LOCAL_ONLY = "--parallel sets the local executor's runs at once; Ray schedules its own"


def plan(spec: StudySpec, study_dir: Path, device: str = "cpu") -> list[Job]:
    """Open-loop references first (cheap), then the runs, largest cost last-in-first-out free."""
    workers = spec.workers or os.cpu_count() or 1
    eval_every = max(1, spec.steps // spec.eval_points)
    jobs = [
        Job(
            algo="open-loop",
            scenario=sc,
            seed=0,
            out_dir=open_loop_dir(study_dir, sc),
            steps=0,
            horizon=spec.horizon,
            eval_every=eval_every,
            curve_episodes=spec.curve_episodes_on(parse_scenario(sc)[0]),
            workers=1,
            conditions=conditions_for(sc, spec.final_episodes_on),
            engine=spec.engine,
            tracking=tracking_for(sc, spec.tracking_seeds),
        )
        for sc in spec.scenarios
    ]
    for seed in range(spec.seeds):
        for sc in spec.scenarios:
            for algo in spec.algos:
                jobs.append(
                    Job(
                        algo=algo,
                        scenario=sc,
                        seed=seed,
                        out_dir=run_dir(study_dir, algo, sc, seed),
                        steps=spec.steps,
                        horizon=spec.horizon,
                        eval_every=eval_every,
                        curve_episodes=spec.curve_episodes_on(parse_scenario(sc)[0]),
                        workers=workers,
                        conditions=conditions_for(sc, spec.final_episodes_on),
                        hyperparams=dict(spec.hyperparams.get(algo, {})),
                        device=device,
                        shareable=spec.shareable,
                        engine=spec.engine,
                        milestones=spec.milestones,
                        tracking=tracking_for(sc, spec.tracking_seeds),
                    )
                )
    return jobs


def select(jobs: Sequence[Job], only: Sequence[str] | None) -> list[Job]:
    """The jobs of the algorithms in `only` (all when None) and every open-loop reference: a part
    of a study to run now, the rest later or elsewhere, under the same spec."""
    return [job for job in jobs if only is None or job.algo == "open-loop" or job.algo in only]


def check_only(spec: StudySpec, only: Sequence[str] | None) -> None:
    """Refuse an --only naming an algorithm that the study does not train."""
    if only is not None:
        bad = [a for a in only if a not in spec.algos]
        if bad or not only:
            raise UsageError(
                f"--only {' '.join(bad) if bad else '(nothing)'}: the study trains {', '.join(spec.algos)}; "
                "choose among those"
            )


def fingerprint_warning(jobs: Sequence[Job]) -> str | None:
    """A line for the user when the env fingerprint here differs from that of runs already in the
    study (made elsewhere or by other code): what is trained here will not be compared with them.
    None when they match or no run records one."""
    recorded: dict[str, int] = {}
    for job in jobs:
        path = job.out_dir / "config.json"
        if path.is_file():
            try:
                config = json.loads(path.read_text())
                value = config.get("fingerprint", {}).get("env") if isinstance(config, dict) else None
            except (ValueError, AttributeError, UnicodeDecodeError):
                continue
            if isinstance(value, str):
                recorded[value] = recorded.get(value, 0) + 1
    if not recorded:
        return None
    from spotbench.envs.config import env_config_for
    from spotbench.train.fingerprint import env_fingerprint

    here = env_fingerprint(env_config_for(jobs[0].scenario, jobs[0].horizon, engine=jobs[0].engine))
    others = {value: n for value, n in recorded.items() if value != here}
    if not others:
        return None
    return (
        f"warning: the environment here has fingerprint {here}, "
        + ", ".join(f"{n} of the study's runs {value}" for value, n in others.items())
        + ": the simulation behaves differently (other code or libraries), and the report gives no verdict "
        "across runs of different fingerprints"
    )


def local_parallel(spec: StudySpec) -> int:
    """Jobs the local process pool runs at once: as many runs of `workers` cores as fit here."""
    cores = os.cpu_count() or 1
    return max(1, cores // (spec.workers or cores))


def check_spec(spec: StudySpec, study_dir: Path) -> bool:
    """Whether `study_dir` already holds this study; refuses a file, a corrupt timing.json, or a
    study with a different spec (rerunning with another grid or budget would mix results), except
    one that adds scenarios to it (adds_scenarios: False, the grown spec to be written)."""
    study_dir = Path(study_dir)
    if study_dir.exists() and not study_dir.is_dir():
        raise UsageError(f"{study_dir} is a file, not a study directory")
    sessions(study_dir)  # a corrupt timing.json stops the study now, not after its last job
    if not (study_dir / SPEC_FILE).is_file():
        return False
    record, previous = json.loads(json.dumps(spec.as_dict())), json.loads(json.dumps(load_spec(study_dir).as_dict()))
    if record == previous:
        return True
    if adds_scenarios(record, previous):
        return False  # the grown spec is written; the runs the study has keep their meaning
    changed = sorted(k for k in record.keys() | previous.keys() if record.get(k) != previous.get(k))
    raise UsageError(f"{study_dir} holds a study with a different spec ({', '.join(changed)}): use another --out")


def adds_scenarios(record: dict[str, object], previous: dict[str, object]) -> bool:
    """Whether spec `record` is `previous` with scenarios appended to its scenario list and nothing
    else changed: the one way a study may grow. Every run it has was planned from its own scenario
    and seed only (plan()), so the runs it has are the runs the grown study would make; the verdict
    study grew this way from the paper's easiest and hardest scenarios to all four."""
    before, after = previous.get("scenario_list"), record.get("scenario_list")
    if not isinstance(before, list) or not isinstance(after, list) or not before:
        return False
    keys = (record.keys() | previous.keys()) - {"scenario_list"}
    others_equal = all(record.get(k) == previous.get(k) for k in keys)
    return others_equal and len(after) > len(before) and after[: len(before)] == before


def run_study(
    spec: StudySpec,
    study_dir: Path,
    executor: Executor | None = None,
    progress: bool = True,
    device: str = "cpu",
    only: Sequence[str] | None = None,
    stop_after_s: float | None = None,
    parallel: int | None = None,
) -> Path:
    """Run (or continue) a study, every run on `device`; with `only`, just the runs of those
    algorithms (and the open-loop references), the rest left for a later call; with
    `stop_after_s`, only what fits in that many seconds (study/deadline.py; `unfinished` says
    what is left); with `parallel`, that many runs at once in the local executor instead of
    `local_parallel(spec)` (the runs compute the same either way). A study directory keeps its
    first spec."""
    study_dir = Path(study_dir)
    check_only(spec, only)
    if stop_after_s is not None and executor is not None:
        raise UsageError(STOP_AFTER_LOCAL_ONLY)
    if parallel is not None and executor is not None:
        raise UsageError(PARALLEL_LOCAL_ONLY)
    if not check_spec(spec, study_dir):
        write_json(study_dir / SPEC_FILE, spec.as_dict())
    if spec.shareable:
        write_gitignore(study_dir)
    jobs = select(plan(spec, study_dir, device), only)
    warning = fingerprint_warning(jobs)
    if warning is not None:
        print(f"spotbench: {warning}", file=sys.stderr)
    cores = os.cpu_count() or 1
    deadline = None
    if stop_after_s is not None:
        deadline = deadline_in(stop_after_s)
        too_long = _longer_than(jobs, deadline)
        if too_long:
            print(f"spotbench: {too_long}", file=sys.stderr)
    executor = executor or LocalExecutor(parallel or local_parallel(spec), deadline)
    bar = None
    if progress:
        from tqdm import tqdm

        desc = f"study {spec.preset}" + (f" ({' '.join(only)} only)" if only else "")
        bar = tqdm(total=len(jobs), unit="job", desc=desc, dynamic_ncols=True)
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
        record_session(study_dir, time.time() - start, cores)  # a failed or stopped session's time counts too
    return study_dir


def _longer_than(jobs: Sequence[Job], deadline: Deadline) -> str | None:
    """A line naming the jobs that cannot start before the deadline, however soon (their estimate
    is longer than the whole stretch), or None."""
    seconds = deadline.remaining_s()
    costs = {job.label: deadline.cost_s(job) for job in jobs if not is_done(job)}
    too_long = sorted((cost, label) for label, cost in costs.items() if cost > seconds)
    if not too_long:
        return None
    cost, label = too_long[-1]
    return (
        f"{len(too_long)} job{'s are' if len(too_long) > 1 else ' is'} estimated to take longer than --stop-after "
        f"{duration(seconds)} (the longest, {label}: {duration(cost)}) and will not start; give a longer stretch"
    )


def unfinished(spec: StudySpec, study_dir: Path, only: Sequence[str] | None = None) -> list[Job]:
    """The study's jobs (those of `only`, when given) that are not done."""
    return [job for job in select(plan(spec, study_dir), only) if not is_done(job)]
