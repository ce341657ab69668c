"""Scaling out: the Ray executor survives a killed worker, the dry-run plan writes nothing, and
bad executor, address and device input is a one-line error."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from procs import TINY_STUDY, check_finished, files, lock_holders

from spotbench.cli import main
from spotbench.errors import UsageError


def _study(study: Path, address: str | None = None) -> list[str]:
    """A process that runs the tiny study on Ray (a local instance, or the cluster at `address`),
    printing one line per finished job."""
    code = (
        "from spotbench.study.ray_executor import RayExecutor; from spotbench.study.runner import run_study; "
        "from spotbench.study.spec import make_spec; "
        f"run_study(make_spec('quick', **{TINY_STUDY!r}), {str(study)!r}, executor=RayExecutor({address!r}))"
    )
    return [sys.executable, "-c", code]


def _finished(study: Path) -> list[Path]:
    return sorted(p.parent.parent for p in study.glob("runs/*/*/*/eval/rough-contact-randomized.json"))


@pytest.mark.slow
def test_ray_study_survives_a_killed_worker_and_reruns_without_work(tmp_path):
    ray = pytest.importorskip("ray")
    study = tmp_path / "study"
    proc = subprocess.Popen(_study(study), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    victim = before = None
    deadline = time.time() + 240
    try:
        while victim is None and time.time() < deadline and proc.poll() is None:
            time.sleep(0.1)
            done = _finished(study)
            # Mid-job: a run with a checkpoint that has not finished, while another has.
            for run in study.glob("runs/*/*/*"):
                if done and run not in done and (run / "checkpoint" / "state.json").is_file():
                    holders = lock_holders(run)
                    if holders:
                        victim, before = (run, holders[0]), {r: files(r) for r in done}
                        break
        assert victim is not None, "no job was caught mid-run"
        run, pid = victim
        assert Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::"), "the lock holder is not a Ray worker"
        os.kill(pid, signal.SIGKILL)
        output, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    assert "will be retried" in output, output  # Ray's own retry, not a lucky finish
    check_finished(study)
    for r, kept in before.items():
        assert files(r) == kept, f"{r} was rewritten"

    # Rerun, joining a running Ray instance by its address: nothing is redone or rewritten.
    everything = files(study)
    context = ray.init(num_cpus=2, include_dashboard=False)
    try:
        rerun = subprocess.run(
            _study(study, context.address_info["gcs_address"]), capture_output=True, text=True, timeout=300
        )
    finally:
        ray.shutdown()
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert rerun.stdout.count("already done") == 5
    assert files(study) == everything


def test_dry_run_prints_the_plan_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["study", "--preset", "paper", "--out", str(out), "--dry-run", "--cluster-cpus", "32"]) == 0
    text = capsys.readouterr().out
    assert "64 jobs: 4 open-loop references and 60 training runs" in text
    assert "79,980,000 gradient" in text  # SAC: 20 runs x (4 M - 1000 random steps) x 1 update
    for needle in ("core-hours", "wall time, this machine", "wall time, Ray cluster of 32 CPUs", "measured on"):
        assert needle in text
    assert not out.exists()

    assert (
        main(
            [
                "study",
                "--preset",
                "quick",
                "--out",
                str(out),
                "--dry-run",
                "--algos",
                "ars",
                "--sensing",
                "contact",
                "--seeds",
                "1",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "2 jobs: 1 open-loop reference and 1 training run " in text and "sac" not in text
    assert not out.exists()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["study", "--executor", "dask", "--out", "x"], "invalid choice: 'dask'"),
        (
            ["study", "--executor", "ray", "--ray-address", f"127.0.0.1:{_closed_port()}", "--out", "x"],
            "cannot reach a Ray cluster",
        ),
        (["study", "--executor", "ray", "--ray-address", "nowhere", "--out", "x"], "expected auto, HOST:PORT"),
        (["study", "--ray-address", "auto", "--out", "x"], "--ray-address needs --executor ray"),
        (["study", "--device", "tpu", "--out", "x"], "invalid choice: 'tpu'"),
        pytest.param(
            ["study", "--device", "cuda", "--out", "x"],
            "no CUDA device",
            marks=pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA present"),
        ),
        pytest.param(
            ["train", "--algo", "sac", "--device", "cuda", "--out", "x"],
            "no CUDA device",
            marks=pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA present"),
        ),
    ],
)
def test_bad_scaling_input_is_a_one_line_error(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "x").exists()


def test_the_device_is_recorded_in_config_json(tmp_path):
    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--algo",
                "ars",
                "--steps",
                "200",
                "--horizon",
                "20",
                "--set",
                "n_delta=2",
                "--set",
                "n_top=1",
                "--eval-episodes",
                "1",
                "--workers",
                "1",
                "--device",
                "auto",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert json.loads((out / "config.json").read_text())["device"] == ("cuda" if torch.cuda.is_available() else "cpu")


def test_ray_jobs_ask_for_what_they_use_and_impossible_requests_are_refused(tmp_path):
    from spotbench.study.ray_executor import _check_resources
    from spotbench.study.runner import plan
    from spotbench.study.spec import make_spec

    jobs = plan(make_spec("paper", workers=4), tmp_path, device="cuda")
    asks = {(j.algo, j.cpus, j.gpus) for j in jobs}
    assert asks == {("open-loop", 1, 0), ("ars", 4, 1), ("sac", 1, 1), ("ppo", 4, 1)}
    _check_resources([{"CPU": 2.0}, {"CPU": 8.0, "GPU": 1.0}], jobs)
    with pytest.raises(UsageError, match="asks for 4 CPUs"):
        _check_resources([{"CPU": 2.0, "GPU": 1.0}], jobs)
    with pytest.raises(UsageError, match="no node of the Ray cluster has a GPU"):
        _check_resources([{"CPU": 8.0}], jobs)
