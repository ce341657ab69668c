"""The commit and fingerprints a run records (spotbench/train/fingerprint.py): the env fingerprint
changes when the simulation changes and not when nothing that decides results does; the trainer
fingerprint follows the hyperparameters; the commit is read from git, and is None outside it."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace

import pytest

import spotbench
from spotbench.envs.config import EnvConfig, env_config_for
from spotbench.machine import avx2_kernel_environment, cpu_flags
from spotbench.robot import spec as robot
from spotbench.sim.config import PhysicsConfig
from spotbench.train.fingerprint import (
    compute_env_fingerprint,
    env_fingerprint,
    source_commit,
    trainer_fingerprint,
)
from spotbench.train.hyperparams import params_for
from spotbench.train.runner import train
from spotbench.train.spec import TrainSpec


@pytest.fixture(scope="module")
def default_env() -> str:
    return env_fingerprint()


def test_every_scenario_seed_and_budget_of_one_code_shares_the_fingerprints(default_env):
    specs = [
        TrainSpec.create("ars", "flat-contact", 0, 2000, horizon=40, hyperparams={"n_delta": 2, "n_top": 1}),
        TrainSpec.create("ars", "rough-no-contact", 3, 9000, horizon=500, hyperparams={"n_delta": 2, "n_top": 1}),
    ]
    records = [s.record() for s in specs]
    assert records[0]["fingerprint"] == records[1]["fingerprint"]
    assert records[0]["fingerprint"]["env"] == default_env and len(default_env) == 16
    assert records[0]["commit"] == source_commit()


def test_the_env_fingerprint_is_the_same_in_another_process(default_env):
    code = "from spotbench.train.fingerprint import compute_env_fingerprint as f; print(f())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == default_env


@pytest.mark.skipif(not {"avx2", "fma"} <= cpu_flags(), reason="the AVX2 kernels need an x86 CPU with AVX2 and FMA")
def test_the_env_fingerprint_is_the_same_with_an_avx2_cpus_kernels(default_env):
    """Issue #30: before spotbench.fused, an AMD EPYC (AVX2 only) got 939ef78e32c37f4b, what this
    test's process got too under OPENBLAS_CORETYPE=Haswell; now every x86 CPU computes the env
    to the same bits."""
    import os

    code = "from spotbench.train.fingerprint import compute_env_fingerprint as f; print(f())"
    env = os.environ | avx2_kernel_environment()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True, env=env)
    assert out.stdout.strip() == default_env


@pytest.mark.parametrize(
    "change",
    [
        pytest.param(lambda c: replace(c, reward=replace(c.reward, slip=0.5001)), id="a reward weight"),
        pytest.param(lambda c: replace(c, gait=replace(c.gait, clearance=0.0401)), id="a gait parameter"),
        pytest.param(lambda c: replace(c, terrain=replace(c.terrain, amplitude=0.0301)), id="the rough ground"),
        pytest.param(
            lambda c: replace(c, randomization=replace(c.randomization, foot_friction=(0.8, 1.5001))),
            id="a randomization range",
        ),
    ],
)
def test_the_env_fingerprint_changes_with_any_real_change_of_the_env(default_env, change):
    assert compute_env_fingerprint(change(EnvConfig())) != default_env


def test_the_env_fingerprint_changes_with_the_physics(default_env):
    fewer_iterations = replace(EnvConfig(), physics=replace(PhysicsConfig(), solver_iterations=10))
    assert compute_env_fingerprint(fewer_iterations) != default_env
    nominal = replace(env_config_for("rough-no-contact", 200), randomize=False)
    assert env_fingerprint(nominal) == default_env  # the scenario's own choices are not the code


def test_the_env_fingerprint_changes_with_the_servo_model(default_env, monkeypatch):
    monkeypatch.setattr(robot, "SERVO", replace(robot.SERVO, deadband=4 * robot.SERVO.deadband))
    assert compute_env_fingerprint() != default_env


def test_the_trainer_fingerprint_follows_the_hyperparameters():
    base = trainer_fingerprint("sac", params_for("sac"))
    assert trainer_fingerprint("sac", params_for("sac")) == base
    assert trainer_fingerprint("sac", params_for("sac", {"learning_rate": 1e-4})) != base
    assert trainer_fingerprint("ppo", params_for("ppo")) != base


def test_a_run_records_its_commit_and_fingerprint(tmp_path, default_env):
    run = train(
        "ars",
        "flat-contact",
        1,
        200,
        tmp_path / "run",
        workers=1,
        eval_every=200,
        eval_episodes=1,
        horizon=20,
        hyperparams={"n_delta": 2, "n_top": 1},
        progress=False,
    )
    config = json.loads((run / "config.json").read_text())
    assert config["fingerprint"] == {
        "env": default_env,
        "trainer": trainer_fingerprint("ars", params_for("ars", {"n_delta": 2, "n_top": 1})),
    }
    commit = config["commit"]
    if commit is not None:  # a git checkout (this repository), else an installed copy
        assert len(commit["sha"]) == 40 and isinstance(commit["dirty"], bool)


def test_the_commit_is_none_outside_git_and_without_git(tmp_path, monkeypatch):
    copy = tmp_path / "spotbench"
    shutil.copytree(spotbench.__path__[0], copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert source_commit(copy) is None  # not in a repository
    if shutil.which("git") is None:
        return
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    assert source_commit(copy) is None  # in a repository that does not track it
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))
    source_commit.cache_clear()
    try:
        assert source_commit() is None
    finally:
        source_commit.cache_clear()
