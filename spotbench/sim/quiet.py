"""PyBullet's C library prints "argv[0]=" to the process's stdout on every connect, which would
corrupt machine-readable output (`--json`), and a build-time banner to stderr when imported, which
every command would show: connects run with file descriptor 1 pointed at /dev/null, and the one
import of PyBullet (spotbench.sim.bullet) with descriptor 2."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def silenced(fd: int = 1) -> Iterator[None]:
    """Point file descriptor `fd` (stdout by default) at /dev/null while the block runs."""
    (sys.stdout if fd == 1 else sys.stderr).flush()
    try:
        saved = os.dup(fd)
    except OSError:  # no such stream at all
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)
