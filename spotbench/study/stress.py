"""A study's stress results (`spotbench stress STUDY_DIR`): RUN/eval/stress.json for every finished
run that keeps a policy, and STUDY/open-loop/<scenario>/eval/stress.json for the open-loop gait of
each scenario (in its runs' environment, on the same seeds), from spotbench/evaluate/stress.py.

Idempotent: a run or gait that has its file is skipped, so that a second call, or one after more
runs have finished, computes only what is missing. Every condition of every walker is one job, run
in parallel over the cores; a walker's file is written, atomically and under its run's lock (the
one `spotbench study` takes), as soon as its last condition is done, so that an interrupted call
keeps every walker it finished. The report's robustness section (report/robustness.py) reads them.

A steering scenario's runs ('-steer') and its commanded gait are stressed on the named commands
(spotbench.evaluate.stress: STRESS_COMMANDS, TRACKING_SEEDS_ON seeds each unless told otherwise);
`episodes` goes to the other scenarios' runs, the tracking options to the steering ones, and an
option that no scenario of the study takes is a UsageError.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spotbench.errors import UsageError
from spotbench.evaluate.stress import (
    Job,
    assemble,
    estimate_seconds,
    run_jobs,
    walker_jobs,
    walker_of,
)
from spotbench.evaluate.stress_families import RESULT_FILE, Family
from spotbench.fileio import write_json
from spotbench.scenarios import is_steering
from spotbench.study.jobs import _locked
from spotbench.study.layout import load_spec, open_loop_dir, run_dir
from spotbench.study.share import keeps_policy
from spotbench.study.sim2sim import check_tracking_options
from spotbench.train.rundir import RunDir

GAIT_KEY = "open_loop"
POLICY_KEY = "policy"


def result_path(folder: Path) -> Path:
    """Where a run (or a scenario's open-loop folder) keeps its stress result."""
    return Path(folder) / "eval" / RESULT_FILE


@dataclass
class Target:
    """One walker of the study to stress: where its result goes, under which key, and its jobs."""

    label: str
    out: Path
    key: str
    jobs: list[Job]
    lock: Path | None
    """The run whose lock the write takes (None for the open-loop folder)."""


def check_options(
    study_dir: Path,
    scenarios: Sequence[str],
    episodes: int | None,
    tracking_seeds: int | None,
    commands: Sequence[str] | None,
) -> None:
    """A UsageError for an option that no scenario of the study takes (or an unknown command)."""
    check_tracking_options(study_dir, scenarios, tracking_seeds, commands)
    if episodes is not None and scenarios and all(is_steering(sc) for sc in scenarios):
        raise UsageError(
            f"--episodes: every scenario of the study {study_dir} is a steering one, stressed on named commands; "
            "give --tracking-seeds (seeds per command) instead"
        )


def study_targets(
    study_dir: Path,
    episodes: int | None,
    families: Sequence[Family],
    log: Callable[[str], None] = print,
    tracking_seeds: int | None = None,
    commands: Sequence[str] | None = None,
) -> list[Target]:
    """What is missing: every finished run with a policy and no result, and each scenario's gait;
    `episodes` for the runs that take no command, `tracking_seeds` and `commands` for those that do."""
    study_dir = Path(study_dir)
    spec = load_spec(study_dir)
    check_options(study_dir, spec.scenarios, episodes, tracking_seeds, commands)
    targets: list[Target] = []
    for scenario in spec.scenarios:
        gait_out = result_path(open_loop_dir(study_dir, scenario))
        gait_needed = not gait_out.is_file()
        for algo in spec.algos:
            for seed in range(spec.seeds):
                run = run_dir(study_dir, algo, scenario, seed)
                label = f"{algo} {scenario} seed {seed}"
                if RunDir(run).state() != "finished" or not keeps_policy(run):
                    log(f"{label}: not finished or no policy kept, skipped")
                    continue
                done = result_path(run).is_file()
                if done and not gait_needed:
                    log(f"{label}: already has {result_path(run).relative_to(study_dir)}")
                    continue
                walker, policy_jobs, gait_jobs = walker_jobs(
                    run, episodes, families, tracking_seeds, commands, strict=False
                )
                if not done:
                    targets.append(Target(label, result_path(run), POLICY_KEY, policy_jobs, run))
                if gait_needed:  # the gait in its scenario's runs' environment, once
                    targets.append(Target(f"open-loop gait {scenario}", gait_out, GAIT_KEY, gait_jobs, None))
                    gait_needed = False
    return targets


def stress_study(
    study_dir: Path,
    episodes: int | None,
    families: Sequence[Family],
    workers: int,
    log: Callable[[str], None] = print,
    tracking_seeds: int | None = None,
    commands: Sequence[str] | None = None,
) -> list[Path]:
    """Write the stress result of every walker study_targets finds; returns the files written."""
    study_dir = Path(study_dir)
    targets = study_targets(study_dir, episodes, families, log, tracking_seeds, commands)
    log(f"{len(targets)} walkers to stress, about {estimate_seconds(all_jobs(targets), workers) / 3600:.1f} h at most")
    owner = {job: t for t in targets for job in t.jobs}
    results: dict[Job, dict[str, Any]] = {}
    written: list[Path] = []

    def done(job: Job, result: dict[str, Any]) -> None:
        results[job] = result
        target = owner[job]
        if all(j in results for j in target.jobs):
            walker = walker_of(target.jobs[0].source, target.key == GAIT_KEY)
            record = assemble(walker, target.jobs, [results[j] for j in target.jobs])
            if target.lock is None:
                write_json(target.out, {GAIT_KEY: record})
            else:
                with _locked(target.lock):
                    write_json(target.out, {"path": target.lock.relative_to(study_dir).as_posix(), POLICY_KEY: record})
            written.append(target.out)

    run_jobs(all_jobs(targets), workers, done, desc=f"stress {study_dir.name}")
    for path in written:
        log(f"written: {path.relative_to(study_dir)}")
    return written


def all_jobs(targets: Sequence[Target]) -> list[Job]:
    """Every job of the targets, walker by walker (so that walkers finish, and are written, in turn)."""
    return [job for t in targets for job in t.jobs]
