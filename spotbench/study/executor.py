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
from spotbench.study.deadline import Deadline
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
    """Jobs in a pool of local processes, `parallel` at a time, started in order. Interrupted
    (Ctrl-C, or any BaseException that is not an Exception), it kills its workers and every
    process they started, at once: every job is idempotent and every file written atomically, so
    a rerun resumes each interrupted run from its last checkpoint. With a `deadline`
    (study/deadline.py) it starts only the jobs that fit in the time left and stops the running
    ones at the deadline the same way, then returns. A job that fails does not stop the others:
    the first failure is raised once every other job has run."""

    def __init__(self, parallel: int, deadline: Deadline | None = None) -> None:
        self.parallel = max(1, parallel)
        self.deadline = deadline

    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        if self.parallel == 1 and self.deadline is None:
            for job in jobs:
                on_done(job, execute_job(job))
            return
        import multiprocessing

        pool = ProcessPoolExecutor(
            self.parallel, mp_context=multiprocessing.get_context("fork"), initializer=_die_with_parent
        )
        waiting, pending = list(jobs), {}
        failure: Exception | None = None
        try:
            while True:
                while waiting and len(pending) < self.parallel:
                    job = waiting.pop(0)
                    if self.deadline is None or self.deadline.fits(job):
                        pending[pool.submit(_pool_job, job)] = job
                if not pending:
                    break
                timeout = None if self.deadline is None else self.deadline.remaining_s()
                done, _ = wait(pending, timeout=timeout, return_when=FIRST_COMPLETED)
                if not done:  # the deadline: what runs now resumes from its checkpoint next time
                    _stop(pool)
                    return
                for future in done:
                    job = pending.pop(future)
                    try:
                        on_done(job, future.result())
                    except Exception as exc:
                        failure = failure or exc
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown(wait=True)
        if failure is not None:
            raise failure


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started; kill the workers and every process they started."""
    workers = list(getattr(pool, "_processes", None) or {})
    pool.shutdown(wait=False, cancel_futures=True)
    kill_tree(workers)
    pool.shutdown(wait=True)
