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

from spotbench.interrupt import kill_tree
from spotbench.study.jobs import Job, execute_job


class Executor(Protocol):
    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        """Execute every job; call on_done(job, message) as each completes. Raise if one fails."""


def _die_with_parent() -> None:
    """Pool workers are killed when the study process dies (even by SIGKILL), so a rerun never
    races an orphan writing the same run (Linux; elsewhere the run lock still prevents it). They
    ignore SIGINT: Ctrl-C is the study process's to handle (it kills them), never a job's result."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _pool_job(job: Job) -> str:
    """execute_job in a pool worker; an interrupt ends the worker, never as the job's result (the
    pool would take it as one and go on to the next job)."""
    try:
        return execute_job(job)
    except KeyboardInterrupt:
        os._exit(130)


class LocalExecutor:
    """Jobs in a pool of local processes. Interrupted (Ctrl-C, or any BaseException that is not
    an Exception), it cancels the jobs not started and kills its workers and every process they
    started, at once: every job is idempotent and every file written atomically, so a rerun
    resumes each interrupted run from its last checkpoint."""

    def __init__(self, parallel: int) -> None:
        self.parallel = max(1, parallel)

    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        if self.parallel == 1:
            for job in jobs:
                on_done(job, execute_job(job))
            return
        import multiprocessing

        pool = ProcessPoolExecutor(
            self.parallel, mp_context=multiprocessing.get_context("fork"), initializer=_die_with_parent
        )
        try:
            pending = {pool.submit(_pool_job, job): job for job in jobs}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    job = pending.pop(future)
                    on_done(job, future.result())
        except Exception:
            pool.shutdown(wait=True)  # the jobs already queued still run, as before
            raise
        except BaseException:
            workers = list(getattr(pool, "_processes", None) or {})
            pool.shutdown(wait=False, cancel_futures=True)
            kill_tree(workers)
            pool.shutdown(wait=True)
            raise
        pool.shutdown(wait=True)
