"""Processes as the interrupt and cluster tests see them: start a command as a terminal would (its
own session and process group), wait until it is busy, send SIGINT to its group, and list what
of it is left (from /proc; zombies, which have ended, do not count)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from spotbench.interrupt import descendants
from spotbench.study.spec import StudySpec

TINY_STUDY = {
    "algos": ("ars", "ppo"),
    "terrains": ("flat",),
    "sensing": ("contact",),
    "seeds": 2,
    "steps": 1200,
    "horizon": 40,
    "eval_points": 3,
    "curve_episodes": 1,
    "final_episodes": 2,
    "workers": 1,
    "hyperparams": {"ars": {"n_delta": 2, "n_top": 1}, "ppo": {"rollout_length": 256, "batch_size": 64}},
}
"""A study of seconds per job, as the preset `tiny` of `spotbench study` in `cli()`."""


def cli(*argv: str) -> list[str]:
    """`spotbench ARGV` with the preset `tiny` (TINY_STUDY) registered beside quick, verdict and paper."""
    StudySpec(preset="tiny", **TINY_STUDY)  # valid, before a subprocess finds out
    code = (
        "import sys; from spotbench.cli import main; from spotbench.study.spec import PRESETS, StudySpec; "
        f"PRESETS['tiny'] = StudySpec(preset='tiny', **{TINY_STUDY!r}); sys.exit(main(sys.argv[1:]))"
    )
    return [sys.executable, "-c", code, *argv]


def start(command: list[str], cwd: Path) -> subprocess.Popen:
    """A command in its own session and process group, as a terminal starts it."""
    return subprocess.Popen(
        command, cwd=cwd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_for(condition: Callable[[], object], proc: subprocess.Popen, timeout: float) -> object:
    """condition()'s first true value while `proc` runs; AssertionError on timeout or exit."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = condition()
        if value:
            return value
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the command ended (status {proc.returncode}) first:\n{out}\n{err}")
        time.sleep(0.05)
    raise AssertionError(f"nothing happened in {timeout} s")


def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2 :].split()  # state, ppid, pgrp, session, ...


def alive(pids: list[int]) -> list[int]:
    """Those of `pids` still running (not ended, not a zombie)."""
    return [pid for pid in pids if (fields := _stat(pid)) is not None and fields[0] not in ("Z", "X")]


def of_session(session: int) -> list[int]:
    """Running processes of a session or process group."""
    found = []
    for entry in Path("/proc").glob("[0-9]*"):
        fields = _stat(int(entry.name))
        if fields is not None and fields[0] not in ("Z", "X") and session in (int(fields[2]), int(fields[3])):
            found.append(int(entry.name))
    return found


def interrupt(proc: subprocess.Popen, timeout: float) -> tuple[float, str, str, list[int]]:
    """Ctrl-C as a terminal sends it (SIGINT to the process group); returns the seconds until the
    command ended, its stdout and stderr, and what of it (its session, everything it had started)
    is still running a second later."""
    tree = [proc.pid, *descendants([proc.pid]), *of_session(proc.pid)]
    started = time.time()
    os.killpg(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise AssertionError(f"still running {timeout} s after SIGINT:\n{out}\n{err}") from None
    took = time.time() - started
    time.sleep(1.0)
    return took, out, err, sorted(set(alive(tree)) | set(of_session(proc.pid)))


def lock_holders(folder: Path) -> list[int]:
    """Processes with a run's .lock open under `folder` (a job running there)."""
    locks = {str(p) for p in Path(folder).rglob(".lock")}
    holders = []
    for fd_dir in Path("/proc").glob("[0-9]*/fd"):
        try:
            if any(os.readlink(fd) in locks for fd in fd_dir.iterdir()):
                holders.append(int(fd_dir.parent.name))
        except OSError:
            continue
    return holders
