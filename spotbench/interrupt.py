"""Ctrl-C stops what it interrupts: the command, and every process it started, at once.

A terminal sends SIGINT to its whole foreground process group: the command and every worker it
forked (a study's pool workers, SB3's SubprocVecEnv and sb3-contrib's AsyncEval environment
processes). Left to themselves, those workers each take the KeyboardInterrupt their own way: a
pool worker as its job's result (and goes on to the next job), an environment worker by exiting,
which its parent then reads as an EOFError or a BrokenPipeError instead of the interrupt.

While `handling()` is in force (the CLI runs every command under it), SIGINT is the business of
the process that installed it alone: a forked worker inherits the handler and ignores the signal,
and the command kills every process below it (SIGKILL; spotbench writes every file atomically and
checkpoints by renames, so a kill loses at most the work since the last checkpoint) and raises
KeyboardInterrupt. Whatever exception its clean-up then meets (a pipe to a killed worker), the
command is `requested()` to stop, and the CLI says "interrupted" and exits 130. A local Ray
instance is among those processes; Ray's driver then finds its cluster gone and shuts down.
Background threads that meet the killed workers (multiprocessing's resource sharer, serving
AsyncEval's pipes, reports a reset connection through sys.excepthook) stay silent once the
interrupt is requested, so that the one line is all a user sees.

/proc lists the processes (Linux); elsewhere nothing is killed here and the workers' own
handling of SIGINT applies.

Two helpers serve every local process pool that spotbench runs (a study's jobs, the stress
suite's episodes): `die_with_parent`, the pool's worker initializer, and `stop_pool`, which stops
such a pool at once.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

_owner: int | None = None
_requested = False
_silenced = False
"""Set by the interrupt and never reset: the threads' reports stay silent until the process ends."""


def requested() -> bool:
    """Whether SIGINT reached the command since `handling()` began."""
    return _requested


def children_of() -> dict[int, list[int]]:
    """Parent pid -> child pids, from /proc (empty where there is no /proc)."""
    tree: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:  # the process ended while we looked
            continue
        fields = text[text.rindex(")") + 2 :].split()  # after "pid (comm) ": state, ppid, pgrp, ...
        tree.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    return tree


def descendants(roots: Iterable[int]) -> list[int]:
    """Every process below `roots` (not the roots themselves), parents before children."""
    tree, found = children_of(), []
    todo = list(roots)
    while todo:
        for child in tree.get(todo.pop(), []):
            if child not in found:
                found.append(child)
                todo.append(child)
    return found


def kill_tree(roots: Iterable[int], include_roots: bool = True) -> list[int]:
    """SIGKILL the processes `roots` (unless include_roots is False) and everything below them;
    returns the pids signalled."""
    roots = list(roots)
    victims = (roots if include_roots else []) + descendants(roots)
    for pid in victims:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    return victims


def die_with_parent() -> None:
    """A pool worker's initializer: the worker is killed when the process that made the pool dies
    (even by SIGKILL), so a rerun never races an orphan writing the same run (Linux; elsewhere the
    run lock still prevents it). It ignores SIGINT: Ctrl-C is the pool owner's to handle (it kills
    its workers), never a job's result. Its torch and OpenMP use one thread unless told otherwise."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


_MANAGER_JOIN_S = 30.0
"""How long `stop_pool` waits for the pool's manager thread; it exits within milliseconds of its
workers' deaths, and a stop must never hang on it."""


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started; kill the workers and every process they started; then wait
    for the pool's manager thread to see them dead and close its wake-up pipe. `shutdown` forgets
    that thread even when it does not wait for it, so a later `shutdown(wait=True)` would join
    nothing: the thread would still be closing the pipe when the interpreter's exit hook writes
    to it (CPython 3.11 does not guard that write: "Bad file descriptor" at exit, 1 exit in 8)."""
    workers = list(getattr(pool, "_processes", None) or {})
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    kill_tree(workers)
    if manager is not None:
        manager.join(timeout=_MANAGER_JOIN_S)


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    global _requested, _silenced
    if os.getpid() != _owner:
        return  # a forked worker: the command stops it, with everything else it started
    _requested = _silenced = True
    kill_tree([os.getpid()], include_roots=False)
    raise KeyboardInterrupt


def _quiet_after_interrupt(hook: Callable[..., Any]) -> Callable[..., Any]:
    """`hook` (an excepthook) until the interrupt is requested; then nothing: what a thread meets
    after the kill (a pipe to a killed worker) is the interrupt's doing, not a second error."""

    def quiet(*args: Any) -> Any:
        if not _silenced:
            return hook(*args)
        return None

    return quiet


@contextmanager
def handling() -> Iterator[None]:
    """Run a command under the handler (from the main thread; elsewhere, as it is)."""
    global _owner, _requested
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _on_sigint)
    saved = _owner, _requested
    hooks = sys.excepthook, threading.excepthook
    _owner, _requested = os.getpid(), False
    sys.excepthook = _quiet_after_interrupt(hooks[0])
    threading.excepthook = _quiet_after_interrupt(hooks[1])
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if not _requested:  # interrupted, the process is ending: its threads may still report
            sys.excepthook, threading.excepthook = hooks
        _owner, _requested = saved
