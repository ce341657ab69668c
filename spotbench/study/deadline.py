"""`spotbench study --stop-after DURATION`: a study run in stretches (a working day, a lease on a
spot machine, a shared workstation's evening) that ends on time and loses nothing it finished.

Within the stretch the local executor starts a job only when its estimated wall time (the dry
run's, study/estimate.py, for a whole run even when it resumes from a checkpoint) fits in what is
left; a job that no longer fits waits for the next stretch. A job still running at the deadline
(its estimate was short: the rates are measured one job alone) is stopped as Ctrl-C stops it and
resumes from its last checkpoint when the same command runs again.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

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


def deadline_in(seconds: float) -> Deadline:
    """A deadline `seconds` from now, jobs costed by the dry run's rates."""
    from spotbench.study.estimate import job_cost, load_rates

    rates = load_rates()
    return Deadline(time.monotonic() + seconds, lambda job: job_cost(job, rates).wall_s)
