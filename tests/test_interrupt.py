"""Ctrl-C stops what it interrupts: SIGINT to the process group, as a terminal sends it, stops
`spotbench train` (with subprocess workers) and a local `spotbench study` with the one line
"interrupted" and exit status 130, leaves no process of it running, loses nothing finished, and a
rerun (or --resume) continues. Real commands in their own process groups; nothing is mocked."""

from __future__ import annotations

import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest
from procs import cli, files, interrupt, lock_holders, start, wait_for

from spotbench.envs.config import EnvConfig
from spotbench.interrupt import die_with_parent, stop_pool
from spotbench.train.hyperparams import ARSParams
from spotbench.train.spec import ars_update_cost

TRAIN = {
    # algo: (workers, steps, overrides): PPO's SubprocVecEnv, ARS's AsyncEval, SAC in one process
    "ppo": (2, 2000, ["rollout_length=256", "batch_size=64"]),
    "ars": (2, 2000, ["n_delta=4", "n_top=2"]),
    "sac": (1, 800, ["learning_starts=100", "buffer_size=5000"]),
}


HORIZON = 50


def _train(algo: str, out: Path, *extra: str) -> list[str]:
    workers, steps, overrides = TRAIN[algo]
    argv = ["train", "--algo", algo, "--workers", str(workers), "--steps", str(steps), "--horizon", str(HORIZON)]
    argv += ["--eval-every", "400", "--eval-episodes", "1", "--out", str(out), "--no-progress", *extra]
    for item in overrides:
        argv += ["--set", item]
    return [sys.executable, "-m", "spotbench.cli", *argv]


def _least_final_steps(algo: str) -> int:
    """Where a finished run's step count ends at the least: its budget; ARS stops short of the
    budget by less than one worst-case update (spotbench.train.runner never lets it overshoot)."""
    _, budget, overrides = TRAIN[algo]
    if algo != "ars":
        return budget
    params = ARSParams(**{k: int(v) for k, v in (item.split("=") for item in overrides)})
    return budget - ars_update_cost(params, EnvConfig(horizon=HORIZON)) + 1


def _curve_steps(run: Path) -> list[int]:
    return [int(line.split(",")[0]) for line in (run / "learning_curve.csv").read_text().splitlines()[1:]]


@pytest.mark.parametrize("algo", TRAIN)
def test_ctrl_c_stops_train_with_its_workers_and_resume_continues(algo, tmp_path):
    run = tmp_path / "run"
    proc = start(_train(algo, run), tmp_path)
    # training: past the first checkpoint (written at the first evaluation), workers started
    wait_for(lambda: (run / "checkpoint" / "state.json").is_file(), proc, timeout=120)
    took, out, err, left = interrupt(proc, timeout=10)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "spotbench: interrupted" and "Traceback" not in err, err
    assert took < 10 and not left, f"{left} still running after {took:.1f} s"
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    assert json.loads((run / "status.json").read_text())["state"] == "running"

    done = start(_train(algo, run, "--resume"), tmp_path)
    out, err = done.communicate(timeout=300)
    assert done.returncode == 0, err
    assert json.loads((run / "status.json").read_text())["state"] == "finished"
    steps = _curve_steps(run)
    assert steps == sorted(set(steps)) and steps[-1] >= _least_final_steps(algo), steps
    assert [s for s in steps if s <= state["env_steps"]], "the curve up to the checkpoint was lost"


@pytest.mark.slow
def test_ctrl_c_stops_a_local_study_and_a_rerun_continues_it(tmp_path):
    study = tmp_path / "study"
    command = cli("study", "--preset", "tiny", "--steps", "4k", "--out", str(study), "--no-report")

    def busy() -> bool:  # the open-loop reference done, two runs training in the two pool workers
        reference = list(study.glob("open-loop/*/eval/*.json"))
        training = [r for r in study.glob("runs/*/*/*") if (r / "checkpoint" / "state.json").is_file()]
        return len(reference) == 3 and len(training) == 2 and len(lock_holders(study)) == 2

    proc = start(command, tmp_path)
    wait_for(busy, proc, timeout=180)
    finished = files(study / "open-loop")
    took, out, err, left = interrupt(proc, timeout=30)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "spotbench: interrupted" and "Traceback" not in err, err
    assert took < 30 and not left, f"{left} still running after {took:.1f} s"
    assert not lock_holders(study), "a job still runs"
    assert out.count(": done ->") == 1, f"a job went on after Ctrl-C: {out}"  # the open-loop reference

    rerun = start(command, tmp_path)
    out, err = rerun.communicate(timeout=600)
    assert rerun.returncode == 0, err
    assert out.count(": done ->") == 4 and out.count("already done") == 1, out  # the reference is kept
    assert "4 finished runs without a sim-to-sim result, 4 without a stress result: `spotbench sim2sim" in out
    assert files(study / "open-loop") == finished
    for run in sorted(study.glob("runs/*/*/*")):
        assert json.loads((run / "status.json").read_text())["state"] == "finished"
        steps = _curve_steps(run)
        assert steps == sorted(set(steps)), f"{run}: a learning-curve row was written twice"
    assert len(list(study.glob("runs/*/*/*"))) == 4


def _sleep(seconds: float) -> None:
    time.sleep(seconds)


def test_a_stopped_pool_leaves_no_thread_for_the_exit_hook_to_race():
    """After `stop_pool` the pool's manager thread has ended and closed its wake-up pipe. Left running,
    it raced CPython 3.11's exit hook, which writes to that pipe unguarded: a "Bad file
    descriptor" traceback after "spotbench: interrupted" in about 1 exit in 8."""
    pool = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork"), initializer=die_with_parent)
    futures = [pool.submit(_sleep, 60.0) for _ in range(3)]
    deadline = time.monotonic() + 30
    while not all(f.running() for f in futures[:2]) and time.monotonic() < deadline:
        time.sleep(0.01)
    manager = pool._executor_manager_thread  # type: ignore[attr-defined]
    wakeup = pool._executor_manager_thread_wakeup  # type: ignore[attr-defined]
    assert manager is not None and manager.is_alive()
    stop_pool(pool)
    assert not manager.is_alive() and wakeup._closed
    assert all(f.done() for f in futures)
