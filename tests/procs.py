"""Processes and studies as the interrupt, scaling and cluster tests see them: start a command as a
terminal would (its own session and process group), wait until it is busy, send SIGINT to its
group, and list what of it is left (from /proc; zombies, which have ended, do not count); the tiny
study those tests run, and what its folders hold."""

from __future__ import annotations

import json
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


def files(folder: Path) -> dict[str, tuple[bytes, int]]:
    """Every file under `folder` with its bytes and mtime (what "nothing was rewritten" compares),
    but the locks and the study's timing.json, which a rerun updates by design."""
    return {
        str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name not in (".lock", "timing.json")
    }


def check_finished(study: Path) -> None:
    """Every run of the tiny study finished and evaluated, its curve written once per point, and no
    partial write left by a killed attempt."""
    runs = sorted(study.glob("runs/*/*/*"))
    assert [str(r.relative_to(study)) for r in runs] == [
        f"runs/{a}/flat-contact/seed{s}" for a in TINY_STUDY["algos"] for s in range(TINY_STUDY["seeds"])
    ]
    for r in runs:
        assert json.loads((r / "status.json").read_text())["state"] == "finished"
        assert len(list((r / "eval").iterdir())) == 3
        steps = [int(line.split(",")[0]) for line in (r / "learning_curve.csv").read_text().splitlines()[1:]]
        assert steps == sorted(set(steps)), f"{r}: a learning-curve row was written twice"
    assert not list(study.rglob("*.tmp")), "a killed attempt left a partial write"
