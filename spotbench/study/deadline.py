"""`spotbench study --stop-after DURATION`: a study run in stretches (a working day, a lease on a
spot machine, a shared workstation's evening) that ends on time and loses nothing it finished.

Within the stretch the local executor starts a job only when its estimated wall time fits in what
is left: the dry run's estimate (study/estimate.py), for the env steps a run still has to train
when it resumes from a checkpoint. A job that no longer fits waits for the next stretch, so a
stretch ends with finished runs (what a shareable study commits) rather than many half-trained
ones. A job still running at the deadline (estimates are of one job alone, and a loaded machine
is slower) is stopped as Ctrl-C stops it and resumes from its last checkpoint next time.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from spotbench.study.estimate import Rates, job_cost, left_to_train, load_rates
from spotbench.study.jobs import Job, is_done


@dataclass(frozen=True)
class Deadline:
    at: float
    """time.monotonic() at which running jobs are stopped."""
    cost_s: Callable[[Job], float]
    """A job's estimated wall time in seconds."""
    clock: Callable[[], float] = field(default=time.monotonic)

    def remaining_s(self) -> float:
        return max(0.0, self.at - self.clock())

    def fits(self, job: Job) -> bool:
        """Whether to start the job now: done already (it only checks its files), or its estimate fits."""
        return is_done(job) or self.cost_s(job) <= self.remaining_s()


def estimated_s(job: Job, rates: Rates) -> float:
    """The dry run's wall-time estimate for what the job has left to do."""
    return job_cost(left_to_train(job), rates).wall_s


def deadline_in(seconds: float) -> Deadline:
    """A deadline `seconds` from now, jobs costed by `estimated_s` at the recorded rates (read once)."""
    return Deadline(time.monotonic() + seconds, functools.partial(estimated_s, rates=load_rates()))
