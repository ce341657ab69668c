"""From simulator to robot: the pickle-free export, the numpy-only controller against the trained
policies on real rollouts, servo calibration, the PCA9685 bytes, and the CLI end to end. The runs
are real (tiny budgets of `spotbench.train`), trained once for the module."""

from __future__ import annotations

import json
import pickle
import shutil
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spotbench.cli import main
from spotbench.commands.deploy_check import deploy_check
from spotbench.deploy import Calibration, Controller, ExportError, ServoCalibration, pca9685
from spotbench.deploy.bundle import ARRAYS_FILE, CALIBRATION_FILE, LEVEL_FILE, SPEC_FILE, sha256
from spotbench.deploy.calibration import DS3218_US_PER_RAD, JOINT_NAMES
from spotbench.deploy.controller import gait_config
from spotbench.envs.config import env_config_for
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.gait.bezier import GaitConfig
from spotbench.robot import spec
from spotbench.train.export import export_run
from spotbench.train.policies import NORMALIZER_FILE, load_policy
from spotbench.train.tiny import TINY, TINY_HORIZON, TINY_SCENARIO, train_tiny

SAC_MOVING = {
    "learning_starts": 200,
    "buffer_size": 5000,
    "checkpoint_every": 100_000,
    "normalize_observations": False,
    "actor_delay": 0,  # an actor that moves, so that its exported weights matter
}
ALGOS = tuple(TINY)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for algo in ALGOS:
        sac = algo == "sac"
        out[algo] = train_tiny(algo, root / algo, SAC_MOVING if sac else None, steps=400 if sac else None)
    # A policy without an observation filter (SAC here), and the same one given ARS's filter.
    shutil.copytree(out["sac"], root / "sac-normalized")
    shutil.copy(out["ars"] / NORMALIZER_FILE, root / "sac-normalized" / NORMALIZER_FILE)
    out["sac-normalized"] = root / "sac-normalized"
    return out


@pytest.fixture(scope="module")
def exports(runs, tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("exports")
    return {name: export_run(run, root / name) for name, run in runs.items()}


@pytest.fixture(scope="module")
def env():
    e = SpotMicroEnv(config=env_config_for(TINY_SCENARIO, TINY_HORIZON))
    yield e
    e.close()


def _record(env: SpotMicroEnv, policy, seed: int) -> tuple[list[np.ndarray], np.ndarray, list[np.ndarray]]:
    """One episode: the observation before each step, the start pose, and the joint targets the
    env commanded at each step (the servo delay is shorter than a control period: by the end of
    the step the bank's target is the command)."""
    assert spec.SERVO.delay < env.dt
    obs, _ = env.reset(seed=seed)
    start = env.world.servos.target.copy()
    seen, targets = [], []
    while True:
        seen.append(obs)
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        targets.append(env.world.servos.target.copy())
        if terminated or truncated:
            return seen, start, targets


@pytest.mark.parametrize("name", [*ALGOS, "sac-normalized"])
def test_act_equals_the_trained_policy_on_real_rollouts(name, runs, exports, env):
    policy, controller = load_policy(runs[name]), Controller.load(exports[name])
    observations = [o for seed in (0, 1) for o in _record(env, policy, seed)[0]]
    expected = np.array([policy(o) for o in observations])
    got = np.array([controller.act(o) for o in observations])
    assert np.abs(expected).max() > 1e-2  # a policy that does something
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
    written = json.loads((exports[name] / SPEC_FILE).read_text())
    assert written["source"]["algo"] == name.split("-")[0] and written["control_dt"] == env.dt
    assert (written["normalizer"] is not None) == (name in ("ars", "ppo", "sac-normalized"))
    assert written["gait"] == json.loads(json.dumps(asdict(env.config.gait)))


@pytest.mark.parametrize("name", ALGOS)
def test_step_replays_a_recorded_episode_to_the_joint_targets_the_env_commanded(name, runs, exports, env):
    observations, start, targets = _record(env, load_policy(runs[name]), seed=7)
    controller = Controller.load(exports[name])
    np.testing.assert_array_equal(controller.reset(), start)
    for obs, commanded in zip(observations, targets):
        # the robot's observation path: sensor readings in, the controller's own gait phases
        np.testing.assert_allclose(controller.observation(**controller.readings(obs)), obs, rtol=0, atol=1e-6)
        np.testing.assert_allclose(controller.step(obs), commanded, rtol=0, atol=1e-6)
    assert len(targets) == TINY_HORIZON


@pytest.mark.parametrize("name", ALGOS)
def test_deploy_check_agrees_with_the_original_run(name, exports):
    result = deploy_check(exports[name], episodes=2)
    assert result["agree"], result["reason"]
    assert result["max_action_error"] < 1e-5 and result["max_target_error"] == 0.0
    assert result["steps"] == 2 * TINY_HORIZON
    for mine, theirs in zip(result["export"], result["original"]):
        assert mine["return"] == pytest.approx(theirs["return"], rel=1e-3, abs=1e-3)
        assert mine["distance"] == pytest.approx(theirs["distance"], rel=1e-3, abs=1e-4)


BLOCKER = (
    """
import sys, json
BLOCKED = ("torch", "stable_baselines3", "sb3_contrib", "pybullet", "gymnasium")
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is blocked")
sys.meta_path.insert(0, Block())
try:
    import torch
    sys.exit("the blocker does not work")
except ImportError:
    pass
from spotbench.deploy import Controller
c = Controller.load(sys.argv[1])
q = c.reset()
obs = c.observation(imu=[0.0, 0.0, 0, 0, 0, 0, 0, 9.81], contacts=[1, 0, 0, 1])
q = c.step(obs)
us = c.pulse_widths(q)
"""
    'print(json.dumps({"q": q.tolist(), "us": us.tolist(), "modules": '
    'sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED + ("spotbench",))}))\n'
)


def test_deploy_imports_only_numpy_robot_and_gait(exports, tmp_path):
    script = tmp_path / "robot.py"
    script.write_text(BLOCKER)
    out = subprocess.run([sys.executable, str(script), str(exports["sac"])], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    allowed = ("spotbench.errors", "spotbench.robot", "spotbench.gait", "spotbench.deploy")
    for module in result["modules"]:  # no blocked package, and of spotbench only these layers
        assert module == "spotbench" or any(module == a or module.startswith(a + ".") for a in allowed), module
    assert len(result["q"]) == 12 and all(np.isfinite(result["us"]))


class _Payload:
    """Unpickling this creates `marker`: proof that a pickle's code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _tamper(export: Path, tmp_path: Path, name: str) -> Path:
    copy = tmp_path / name
    shutil.copytree(export, copy)
    return copy


def _rehash(export: Path) -> None:
    """What an attacker would do as well: make controller.json's hash match the new file."""
    spec_ = json.loads((export / SPEC_FILE).read_text())
    spec_["arrays"]["sha256"] = sha256(export / ARRAYS_FILE)
    (export / SPEC_FILE).write_text(json.dumps(spec_))


def test_a_pickle_in_the_export_is_refused_and_never_runs(exports, tmp_path, capsys):
    marker = tmp_path / "code-ran"
    raw = _tamper(exports["ars"], tmp_path, "raw")  # the array file replaced by a pickle
    (raw / ARRAYS_FILE).write_bytes(pickle.dumps(_Payload(marker)))
    unhashed = _tamper(exports["ars"], tmp_path, "unhashed")
    (unhashed / ARRAYS_FILE).write_bytes(pickle.dumps(_Payload(marker)))
    _rehash(raw)
    inner = _tamper(exports["ars"], tmp_path, "inner")  # an npz whose member is a pickled object
    np.savez(inner / ARRAYS_FILE, allow_pickle=True, **{"policy.0.weight": np.array([_Payload(marker)], dtype=object)})
    _rehash(inner)
    calib = _tamper(exports["ars"], tmp_path, "calib")  # the servo calibration replaced by a pickle
    (calib / CALIBRATION_FILE).write_bytes(pickle.dumps(_Payload(marker)))
    for bad, words in (
        (raw, "pickled data is refused"),
        (unhashed, "SHA-256"),
        (inner, "pickled data is refused"),
        (calib, "not a JSON file"),
    ):
        with pytest.raises(ExportError) as err:
            Controller.load(bad)
        assert words in str(err.value) and "\n" not in str(err.value)
        capsys.readouterr()
        assert main(["deploy-check", str(bad)]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], lines
    assert not marker.exists()


def test_an_export_for_another_robot_or_gait_is_refused(exports, tmp_path):
    for name, edit, words in (
        ("robot", lambda s: s["robot"].update(upper_leg=0.12), "upper_leg"),
        ("gait", lambda s: s["gait"].update(swing_shape="c1"), "swing_shape"),
        ("layout", lambda s: s["observation"]["segments"].pop(), "observation layout"),
    ):
        bad = _tamper(exports["ppo"], tmp_path, name)
        spec_ = json.loads((bad / SPEC_FILE).read_text())
        edit(spec_)
        (bad / SPEC_FILE).write_text(json.dumps(spec_))
        with pytest.raises(ExportError, match=words):
            Controller.load(bad)
    assert gait_config(json.loads(json.dumps(asdict(GaitConfig(period=0.4))))) == GaitConfig(period=0.4)


def test_default_calibration_is_the_documented_ds3218_one():
    calibration = Calibration.ds3218()
    assert [s.name for s in calibration.servos] == list(JOINT_NAMES) and list(calibration.channels) == list(range(12))
    assert all(s.centre_us == 1500 and abs(abs(s.us_per_rad) - DS3218_US_PER_RAD) < 1e-3 for s in calibration.servos)
    assert all(500 <= s.min_us < s.max_us <= 2500 for s in calibration.servos)
    limits = calibration.pulse_widths(spec.JOINT_LIMITS_LOWER), calibration.pulse_widths(spec.JOINT_LIMITS_UPPER)
    assert np.allclose(np.minimum(*limits), calibration.min_us, atol=0.1) and np.allclose(
        np.maximum(*limits), calibration.max_us, atol=0.1
    )


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=12, max_size=12),
    st.floats(-3000, 3000).filter(lambda g: abs(g) > 1),
)
def test_pulse_widths_never_leave_the_limits(q, gain):
    base = Calibration.ds3218().as_dict()
    for i, servo in enumerate(base["servos"]):
        servo.update(us_per_rad=gain if i % 2 else -gain, min_us=900.0 + i, max_us=2100.0 - i)
    calibration = Calibration([ServoCalibration(**s) for s in base["servos"]])
    us = calibration.pulse_widths(np.array(q))
    assert np.all(us >= calibration.min_us) and np.all(us <= calibration.max_us)


def test_bad_calibration_and_angles_are_one_line_errors(tmp_path):
    calibration = Calibration.ds3218()
    with pytest.raises(ValueError, match="FR_hip"):
        calibration.pulse_widths(np.where(np.arange(12) == 4, np.nan, 0.0))
    data = calibration.as_dict()
    data["servos"][2]["max_us"] = 100.0
    path = tmp_path / "servos.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ExportError, match="FL_knee.*min_us < max_us"):
        Calibration.load(path)
    data["servos"][2] = {"name": "FL_knee"}
    path.write_text(json.dumps(data))
    with pytest.raises(ExportError, match="FL_knee lacks"):
        Calibration.load(path)


class _RecordingBus:
    """Captures the bytes an smbus2.SMBus would put on the wire (no chip is involved)."""

    def __init__(self) -> None:
        self.writes: list[tuple[int, int, list[int]]] = []

    def write_byte_data(self, address: int, register: int, value: int) -> None:
        self.writes.append((address, register, [value]))

    def write_i2c_block_data(self, address: int, register: int, data: list[int]) -> None:
        self.writes.append((address, register, list(data)))


def test_pca9685_register_bytes_follow_the_datasheet():
    # 7.3.5: prescale = round(25 MHz / (4096 x rate)) - 1; its example, 200 Hz -> 0x1E (the reset value)
    assert pca9685.prescale(200) == 0x1E and pca9685.prescale(50) == 121 == 0x79
    # 7.3.3 example 1: ON at 409 (0x199), OFF at 1228 (0x4CC) -> ON_L 0x99, ON_H 0x01, OFF_L 0xCC, OFF_H 0x04
    assert pca9685.channel_write(0, off=1228, on=409) == (0x06, [0x99, 0x01, 0xCC, 0x04])
    assert pca9685.channel_write(15, off=0)[0] == 0x42  # LED15_ON_L (table 4)
    # one count at 50 Hz is 122 / 25 MHz = 4.88 us: 1500 us -> 307, 500 -> 102, 2500 -> 512
    assert pca9685.pulse_counts(np.array([1500.0, 500.0, 2500.0]), 121).tolist() == [307, 102, 512]
    bus = _RecordingBus()
    chip = pca9685.Pca9685(bus, address=0x40)
    chip.start()
    # MODE1 SLEEP (0x10) set before PRE_SCALE (0xFE) is written, which only works asleep, and every
    # output full-off (ALL_LED_OFF_H, 0xFD) so that no earlier pulse comes back; then awake with
    # auto-increment (0x20), and after the oscillator's 500 us, RESTART (0x80)
    assert bus.writes == [
        (0x40, 0x00, [0x11]),
        (0x40, 0xFD, [0x10]),
        (0x40, 0xFE, [0x79]),
        (0x40, 0x01, [0x04]),
        (0x40, 0x00, [0x21]),
        (0x40, 0x00, [0xA1]),
    ]
    bus.writes.clear()
    calibration = Calibration.ds3218()
    centres = np.array([s.centre_rad for s in calibration.servos])
    chip.write(calibration.pulse_widths(centres), calibration.channels)
    assert bus.writes == [(0x40, 0x06 + 4 * ch, [0, 0, 0x33, 0x01]) for ch in range(12)]  # 307 = 0x133 each
    bus.writes.clear()
    chip.release()
    assert bus.writes == [(0x40, 0xFD, [0x10])]  # ALL_LED_OFF_H full-off bit


def test_export_and_deploy_check_end_to_end(runs, tmp_path, capsys):
    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "spotbench.cli", *args], capture_output=True, text=True, timeout=300
        )

    out = tmp_path / "robot"
    done = cli("export", str(runs["ppo"]), "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted([SPEC_FILE, ARRAYS_FILE, CALIBRATION_FILE])
    check = cli("deploy-check", str(out), "--episodes", "2")
    assert check.returncode == 0 and check.stdout.strip().endswith("agree"), check.stdout + check.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for args in (
        ["export", str(runs["ppo"]), "--out", str(out)],
        ["export", str(tmp_path), "--out", str(tmp_path / "x")],
        ["deploy-check", str(out), "--episodes", "0"],
    ):
        capsys.readouterr()
        assert main(args) == 2, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("spotbench: error:"), (args, lines)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before and not (tmp_path / "x").exists()
    # a new policy replacing the export keeps the robot's own calibration (servos.json, imu.json)
    (out / CALIBRATION_FILE).write_text(before[CALIBRATION_FILE].decode().replace("1500", "1510"))
    (out / LEVEL_FILE).write_text('{"robot": "its level calibration"}')
    robot = {name: (out / name).read_bytes() for name in (CALIBRATION_FILE, LEVEL_FILE)}
    capsys.readouterr()
    assert main(["export", str(runs["sac"]), "--out", str(out), "--force"]) == 0
    assert "servos.json and imu.json kept from the export it replaced" in capsys.readouterr().out
    assert {name: (out / name).read_bytes() for name in robot} == robot and b"1510" in robot[CALIBRATION_FILE]
    assert (out / SPEC_FILE).is_file() and (out / ARRAYS_FILE).is_file()


def test_the_controller_makes_the_last_action_observation_itself(tmp_path):
    """With last_action_observation the controller fills in the previous (filtered) action as
    the simulator does, and still reproduces the env's joint targets."""
    extra = {"last_action_observation": True}
    run = train_tiny("ppo", tmp_path / "ppo", env_overrides=extra)
    controller = Controller.load(export_run(run, tmp_path / "export"))
    env = SpotMicroEnv(config=env_config_for(TINY_SCENARIO, TINY_HORIZON, **extra))
    try:
        observations, start, targets = _record(env, load_policy(run), seed=3)
    finally:
        env.close()
    np.testing.assert_array_equal(controller.reset(), start)
    for obs, commanded in zip(observations, targets):
        np.testing.assert_allclose(controller.observation(**controller.readings(obs)), obs, rtol=0, atol=1e-6)
        np.testing.assert_allclose(controller.step(obs), commanded, rtol=0, atol=1e-6)
