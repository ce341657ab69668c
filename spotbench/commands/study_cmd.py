"""`spotbench study` and `spotbench report`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from spotbench.commands.options import duration_s, positive_int, step_count
from spotbench.errors import UsageError
from spotbench.scenarios import SENSING, TERRAINS
from spotbench.sim.config import ENGINES
from spotbench.study.spec import PRESETS
from spotbench.train.device import DEVICES
from spotbench.train.hyperparams import ALGORITHMS

if TYPE_CHECKING:
    from spotbench.study.spec import StudySpec

EXECUTORS = ("local", "ray")


def register_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="train and evaluate the grid algorithms x terrains x sensing x seeds (resumable)")
    p.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default="quick",
        help=(
            "quick (under 30 min on 2 cores), verdict (ARS, SAC, PPO x the paper's four scenarios x 5 seeds "
            "x 300 k steps, its finished runs exported pickle-free for sharing) or paper (the full grid)"
        ),
    )
    p.add_argument("--out", type=Path, required=True, help="study directory (rerun with the same one to resume)")
    p.add_argument("--algos", nargs="+", choices=ALGORITHMS, help="algorithms to train (default: the preset's)")
    p.add_argument("--terrains", nargs="+", choices=TERRAINS, help="training terrains (default: the preset's)")
    p.add_argument("--sensing", nargs="+", choices=SENSING, help="sensing scenarios (default: the preset's)")
    p.add_argument("--seeds", type=positive_int, help="number of seeds, 0 .. N-1 (default: the preset's)")
    p.add_argument(
        "--steps",
        type=step_count,
        help="env steps per run, the same for every algorithm, e.g. 300k or 4M (default: the preset's)",
    )
    p.add_argument("--workers", type=positive_int, help="environment workers per run (default: the preset's)")
    p.add_argument(
        "--parallel",
        type=positive_int,
        metavar="N",
        help=(
            "runs the local executor trains at once (default: as many as fit, cores // workers per run); "
            "fewer where runs side by side slow each other down, e.g. --parallel 1 for SAC on a CPU without "
            "native bfloat16. What each run computes is the same either way"
        ),
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        help="physics engine of every run, recorded in the study's spec (default: the preset's, pybullet)",
    )
    p.add_argument(
        "--only",
        nargs="+",
        choices=ALGORITHMS,
        metavar="ALGO",
        help=(
            "run now only the runs of these algorithms (ars, sac, ppo) and the open-loop references, "
            "leaving the study's spec and its other runs as they are: rerun with the same --out and "
            "another --only (or none) to run the rest, later or on another machine; the dry run "
            "counts only these. Unlike --algos, which changes the study itself"
        ),
    )
    p.add_argument(
        "--device",
        choices=DEVICES,
        default="cpu",
        help="torch device of every run (recorded in its config.json); cuda without a CUDA device is an error",
    )
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local process pool, or Ray tasks (a local Ray instance, or a cluster with --ray-address)",
    )
    p.add_argument(
        "--ray-address",
        metavar="ADDRESS",
        help="join a running Ray cluster: auto, HOST:PORT or ray://HOST:PORT (with --executor ray)",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print the jobs, env steps, updates and estimated core-hours and wall time; write nothing",
    )
    p.add_argument(
        "--cluster-cpus",
        type=positive_int,
        nargs="+",
        metavar="N",
        help="cluster sizes for the dry run's wall time (default 16 64 256)",
    )
    p.add_argument(
        "--stop-after",
        type=duration_s,
        metavar="DURATION",
        help=(
            "stop in this long (e.g. 90m, 2h, 1h30m): start only the jobs whose estimated time fits, stop any still "
            "running at the end (it resumes from its checkpoint); rerun the same command to continue"
        ),
    )
    p.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_study_cmd)


def register_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="figures and report.md for a study directory")
    p.add_argument(
        "study_dir", type=Path, help="a study directory (spotbench study --out); the report goes into its report/"
    )
    p.set_defaults(func=run_report_cmd)


def run_study_cmd(args: argparse.Namespace) -> int:
    from spotbench.report.build import write_report
    from spotbench.study.runner import PARALLEL_LOCAL_ONLY, STOP_AFTER_LOCAL_ONLY, run_study, unfinished
    from spotbench.study.spec import make_spec
    from spotbench.train.device import resolve_device

    spec = make_spec(
        args.preset,
        algos=args.algos,
        terrains=args.terrains,
        sensing=args.sensing,
        seeds=args.seeds,
        steps=args.steps,
        workers=args.workers,
        engine=args.engine,
    )
    if args.ray_address is not None and args.executor != "ray":
        raise UsageError("--ray-address needs --executor ray")
    if args.cluster_cpus is not None and (not args.dry_run or min(args.cluster_cpus) < 1):
        raise UsageError("--cluster-cpus takes positive numbers, with --dry-run")
    if args.stop_after is not None and args.dry_run:
        raise UsageError("--stop-after limits a study that runs; a dry run starts nothing")
    if args.stop_after is not None and args.executor != "local":
        raise UsageError(STOP_AFTER_LOCAL_ONLY)
    if args.parallel is not None and args.executor != "local":
        raise UsageError(PARALLEL_LOCAL_ONLY)
    # The local pool runs here, so the device is checked here; a Ray job's device is checked on
    # the node that runs it, and the cluster's GPUs by the executor.
    device = resolve_device(args.device) if args.executor == "local" else args.device
    if args.dry_run:
        print(_plan_text(spec, args.out, device, args.cluster_cpus, args.only, args.parallel))
        return 0
    executor = None
    if args.executor == "ray":
        from spotbench.study.ray_executor import RayExecutor

        executor = RayExecutor(args.ray_address)
    study = run_study(
        spec,
        args.out,
        executor=executor,
        progress=not args.no_progress,
        device=device,
        only=args.only,
        stop_after_s=args.stop_after,
        parallel=args.parallel,
    )
    left = unfinished(spec, study, args.only) if args.stop_after is not None else []
    if left:
        print(
            f"study stopped (--stop-after): {len(left)} job{'s' if len(left) != 1 else ''} left in {study} "
            f"({', '.join(job.label for job in left)}); run the same command to continue"
        )
    else:
        print(f"study finished: {study}")
    hint = _evaluations_hint(study)
    if hint:
        print(hint)
    if not args.no_report:
        print(f"report: {write_report(study)}")
    return 0


def _evaluations_hint(study: Path) -> str | None:
    """What the report's transfer and robustness sections still lack, and the commands that add
    it (they are separate, idempotent steps: spotbench/study/sim2sim.py, spotbench/study/stress.py)."""
    from spotbench.study import sim2sim, stress
    from spotbench.study.layout import load_spec, run_dir
    from spotbench.study.share import keeps_policy

    spec = load_spec(study)
    runs = [run_dir(study, a, sc, k) for a in spec.algos for sc in spec.scenarios for k in range(spec.seeds)]
    runs = [run for run in runs if keeps_policy(run)]
    transfer = sum(not sim2sim.result_path(run).is_file() for run in runs)
    stressed = sum(not stress.result_path(run).is_file() for run in runs)
    if not transfer and not stressed:
        return None
    return (
        f"{transfer} finished run{'s' if transfer != 1 else ''} without a sim-to-sim result, {stressed} without a "
        "stress result: "
        f"`spotbench sim2sim {study}` and `spotbench stress {study}` add them (the report's transfer and "
        "robustness sections)"
    )


def _plan_text(
    spec: StudySpec,
    study_dir: Path,
    device: str,
    cluster_cpus: list[int] | None,
    only: list[str] | None = None,
    parallel: int | None = None,
) -> str:
    import os

    from spotbench.study.estimate import DEFAULT_CLUSTER_CPUS, format_plan, load_rates
    from spotbench.study.runner import check_only, check_spec, fingerprint_warning, local_parallel, plan, select

    check_only(spec, only)
    check_spec(spec, study_dir)
    jobs = select(plan(spec, study_dir, device), only)
    warning = fingerprint_warning(jobs)
    return ("" if warning is None else warning + "\n") + format_plan(
        spec,
        jobs,
        study_dir,
        load_rates(),
        os.cpu_count() or 1,
        parallel or local_parallel(spec),
        cluster_cpus or DEFAULT_CLUSTER_CPUS,
        only=only,
    )


def run_report_cmd(args: argparse.Namespace) -> int:
    from spotbench.report.build import write_report

    print(f"report: {write_report(args.study_dir)}")
    return 0
