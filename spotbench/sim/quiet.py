"""PyBullet's C library prints to the process's stdout ("pybullet build time", "argv[0]=") on
import and on every connect. That would corrupt machine-readable output (`--json`), so those two
moments run with file descriptor 1 pointed at /dev/null."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def silent_stdout() -> Iterator[None]:
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no stdout at all
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        _flush_c_stdio()  # the C library buffers stdout when it is a pipe: drain it into /dev/null
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _flush_c_stdio() -> None:
    import ctypes
    import ctypes.util

    for name in (ctypes.util.find_library("c") or "libc.so.6", None):
        try:
            ctypes.CDLL(name).fflush(None)
            return
        except (OSError, AttributeError):
            continue
