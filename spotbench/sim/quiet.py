"""PyBullet's C library prints "argv[0]=" to the process's stdout on every connect, which would
corrupt machine-readable output (`--json`): connects run with file descriptor 1 pointed at
/dev/null. (Its import banner goes to stderr and does no harm there.)"""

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
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)

