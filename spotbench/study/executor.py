"""How a study's jobs run. The interface is one method, `run(jobs, on_done)`: a job is a
picklable description, executed by `execute_job`, which is idempotent (it skips what is already
on disk), so any executor may run a job twice or after a crash. The default runs jobs in local
processes, as many at once as fit the cores; `RayExecutor` (ray_executor.py) ships the same
`execute_job(job)` calls to the machines of a Ray cluster over a shared filesystem.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Protocol

from spotbench.interrupt import die_with_parent, stop_pool
from spotbench.study.deadline import Deadline
from spotbench.study.jobs import Job, execute_job


class Executor(Protocol):
    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        """Execute the jobs; call on_done(job, message) as each completes; raise if one fails. Every
        job runs unless the executor has a deadline (LocalExecutor's), which may leave some for later."""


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
    ones at the deadline the same way. A job that fails does not stop the others: the first
    failure is raised once the rest have run (or the deadline has come)."""

    def __init__(self, parallel: int, deadline: Deadline | None = None) -> None:
        self.parallel = max(1, parallel)
        self.deadline = deadline

    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        failures: list[Exception] = []
        if self.parallel == 1 and self.deadline is None:
            for job in jobs:
                try:
                    on_done(job, execute_job(job))
                except Exception as exc:
                    failures.append(exc)
        else:
            self._pool(jobs, on_done, failures)
        if failures:
            raise failures[0]

    def _pool(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None], failures: list[Exception]) -> None:
        import multiprocessing

        pool = ProcessPoolExecutor(
            self.parallel, mp_context=multiprocessing.get_context("fork"), initializer=die_with_parent
        )
        waiting, pending = list(jobs), {}

        def report(future: Future, job: Job) -> None:
            try:
                on_done(job, future.result())
            except Exception as exc:
                failures.append(exc)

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
                    stop_pool(pool)
                    for future, job in pending.items():  # one may have finished as the deadline came
                        if future.done() and not future.cancelled() and future.exception() is None:
                            report(future, job)
                    return
                for future in done:
                    report(future, pending.pop(future))
        except Exception:
            pool.shutdown(wait=True)  # not a job's failure: the running jobs finish, no new one starts
            raise
        except BaseException:
            stop_pool(pool)
            raise
        pool.shutdown(wait=True)
