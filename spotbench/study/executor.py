"""How a study's jobs run. The interface is one method, `run(jobs, on_done)`: a job is a
picklable description, executed by `execute_job`, which is idempotent (it skips what is already
on disk), so any executor may run a job twice or after a crash. The default runs jobs in local
processes, as many at once as fit the cores; `RayExecutor` (ray_executor.py) ships the same
`execute_job(job)` calls to the machines of a Ray cluster over a shared filesystem.
"""

from __future__ import annotations

import ctypes
import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Protocol

from spotbench.study.jobs import Job, execute_job


class Executor(Protocol):
    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        """Execute every job; call on_done(job, message) as each completes. Raise if one fails."""


def _die_with_parent() -> None:
    """Pool workers are killed when the study process dies (even by SIGKILL), so a rerun never
    races an orphan writing the same run (Linux; elsewhere the run lock still prevents it)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    os.environ.setdefault("OMP_NUM_THREADS", "1")


class LocalExecutor:
    """Jobs in a pool of local processes."""

    def __init__(self, parallel: int) -> None:
        self.parallel = max(1, parallel)

    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        if self.parallel == 1:
            for job in jobs:
                on_done(job, execute_job(job))
            return
        import multiprocessing

        with ProcessPoolExecutor(
            self.parallel, mp_context=multiprocessing.get_context("fork"), initializer=_die_with_parent
        ) as pool:
            pending = {pool.submit(execute_job, job): job for job in jobs}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    job = pending.pop(future)
                    on_done(job, future.result())
