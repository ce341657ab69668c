"""The pilot behind the stress suite's episode counts (spotbench/evaluate/stress.py, EPISODES): a few
committed policies and the open-loop gait at the nominal level and at three hard levels, on the
stress seeds, with the spread that decides how many episodes a normalized return needs.

    python scripts/stress_pilot.py RUN [RUN ...] --episodes 16 --out /tmp/stress-pilot.json
    python scripts/stress_pilot.py --smoke     # one committed policy, 2 episodes, nothing written

Per walker and level: the normalized return R = mean(level) / mean(nominal) over the same seeds,
and the standard deviation over episodes of (level_i - R nominal_i) / mean(nominal), whose value
over sqrt(n) is R's standard error with n episodes (the delta method for a ratio of paired means);
and the measured wall seconds per control step, the rate the cost estimate uses.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from spotbench.evaluate.stress import FAMILY, NOMINAL, Job, run_jobs, walker_jobs
from spotbench.fileio import write_json

SMOKE_POLICY = Path(__file__).resolve().parent.parent / "docs/verdict-study/runs/ars/flat-contact/seed0"
LEVELS = {"imu_noise": 8.0, "friction": 0.3, "pushes": 2.0}
"""The hard levels of the pilot, one per family of another kind (sensing, ground, pushes)."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policies", nargs="*", type=Path)
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--smoke", action="store_true", help="one committed policy, 2 episodes: that it runs")
    args = parser.parse_args()
    if args.smoke:
        args.policies, args.episodes, args.out = [SMOKE_POLICY], 2, None
    elif not args.policies or args.out is None:
        parser.error("give the policies to pilot and --out")
    jobs: list[Job] = []
    gaits: set[str] = set()
    for path in args.policies:
        policy_jobs, gait_jobs = (_pilot_jobs(path, args.episodes, gait) for gait in (False, True))
        jobs += policy_jobs
        if policy_jobs[0].terrain not in gaits:  # one open-loop gait per terrain
            gaits.add(policy_jobs[0].terrain)
            jobs += gait_jobs
    results: dict[Job, dict] = {}
    start = time.perf_counter()
    run_jobs(jobs, args.workers, results.__setitem__, desc="pilot")
    wall = time.perf_counter() - start
    rows = []
    for job in jobs:
        if job.level is None:
            continue
        same = next(j for j in jobs if (j.source, j.gait, j.level) == (job.source, job.gait, None))
        nominal = np.array(results[same]["returns"])
        level = np.array(results[job]["returns"])
        ratio = level.mean() / nominal.mean()
        spread = float(np.std((level - ratio * nominal) / nominal.mean(), ddof=1))
        rows.append(
            {
                "walker": ("gait beside " if job.gait else "") + job.source,
                "terrain": job.terrain,
                "level": f"{job.family}={job.level:g}",
                "nominal_return": float(nominal.mean()),
                "normalized_return": float(ratio),
                "episode_sd": spread,
                "se_at_episodes": spread / np.sqrt(len(level)),
                "fall_rate": results[job]["fall_rate"],
            }
        )
    run = sum(len(j.seeds) for j in jobs)
    record = {"episodes": args.episodes, "workers": args.workers, "wall_s": wall, "episodes_run": run, "rows": rows}
    if args.out is not None:
        write_json(args.out, record)
    print(json.dumps({k: v for k, v in record.items() if k != "rows"}))
    for r in rows:
        print(
            f"{r['walker'][-48:]:48} {r['level']:16} nominal {r['nominal_return']:7.1f} normalized "
            f"{r['normalized_return']:6.3f} sd {r['episode_sd']:.3f} se {r['se_at_episodes']:.3f} "
            f"falls {r['fall_rate']:.0%}"
        )


def _pilot_jobs(path: Path, episodes: int, gait: bool) -> list[Job]:
    """The nominal and the pilot's hard levels for the policy at `path` (or the gait beside it)."""
    _, policy_jobs, gait_jobs = walker_jobs(path, episodes, [FAMILY[name] for name in LEVELS])
    chosen = gait_jobs if gait else policy_jobs
    return [j for j in chosen if j.family == NOMINAL or LEVELS.get(j.family) == j.level]


if __name__ == "__main__":
    main()
