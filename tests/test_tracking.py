"""Steering policies end to end (issue 41): the named commands and their tracking evaluation, a
steering policy's export and the numpy controller that takes the command beside the sensors,
and a study job that tracks. Real environments and tiny real runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from spotbench.deploy import Controller
from spotbench.deploy.bundle import SPEC_FILE
from spotbench.envs.config import CommandConfig, env_config_for
from spotbench.envs.rollout import open_loop_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.evaluate.tracking import (
    commanded_pose,
    compare_tracking,
    evaluate_tracking,
    summarize_tracking,
    track_run,
    tracking_path,
)
from spotbench.evaluate.watch import load_walker
from spotbench.gait.command import Command
from spotbench.steering import TRACKING_COMMANDS
from spotbench.study.jobs import Job, execute_job, is_done, tracking_for
from spotbench.study.share import is_exported
from spotbench.train.export import export_run
from spotbench.train.policies import load_policy
from spotbench.train.tiny import train_tiny

STEER = "flat-no-contact-steer"
HORIZON = 150


@pytest.fixture(scope="module")
def steer_run(tmp_path_factory):
    return train_tiny("ppo", tmp_path_factory.mktemp("runs") / "ppo", scenario=STEER)


@pytest.fixture(scope="module")
def steer_env():
    env = SpotMicroEnv(config=env_config_for(STEER, HORIZON))
    yield env
    env.close()


def test_the_named_commands_lie_inside_the_training_ranges():
    ranges = CommandConfig().ranges
    for name, command in TRACKING_COMMANDS.items():
        for value, (low, high) in zip(command, ranges):
            assert low <= value <= high, name
    kinds = {tuple(np.sign(c)) for c in TRACKING_COMMANDS.values()}
    assert (0, 0, 0) in kinds and (0, 0, 1) in kinds and (0, 0, -1) in kinds  # stop and turns in place


@pytest.mark.parametrize("command", [(0.2, 0.0, 0.0), (0.0, -0.1, 0.0), (0.15, 0.05, 0.5), (0.0, 0.0, -0.8)])
def test_the_commanded_pose_is_the_integral_of_the_command(command):
    x, y, yaw, dt = 0.3, -0.2, 0.7, 1e-4
    for _ in range(int(2.0 / dt)):
        vx, vy, wz = command
        x += (vx * math.cos(yaw) - vy * math.sin(yaw)) * dt
        y += (vx * math.sin(yaw) + vy * math.cos(yaw)) * dt
        yaw += wz * dt
    np.testing.assert_allclose(commanded_pose(command, 2.0, (0.3, -0.2, 0.7)), [x, y, yaw], atol=1e-4)


def test_the_commanded_gait_tracks_turns_and_stops_still(steer_env):
    commands = {name: TRACKING_COMMANDS[name] for name in ("turn-left", "forward-fast", "stop")}
    episodes = evaluate_tracking(steer_env, open_loop_policy(), [11, 12], commands)
    summary = summarize_tracking(episodes)["commands"]
    assert summary["turn-left"]["mean_wz"] > 0.5 * TRACKING_COMMANDS["turn-left"][2]
    assert summary["forward-fast"]["mean_vx"] > 0.5 * TRACKING_COMMANDS["forward-fast"][0]
    assert summary["stop"]["error"] < 0.02 and summary["stop"]["drift"] < 0.05
    assert len(episodes[0].path) == HORIZON // 10 + 1
    same = compare_tracking(episodes, episodes)  # a policy against itself: no gain, not "tracks"
    assert same.gain == 0.0 and not same.tracks


def test_a_steering_export_takes_the_command_beside_the_sensors(steer_run, steer_env, tmp_path):
    export = export_run(steer_run, tmp_path / "export")
    spec = json.loads((export / SPEC_FILE).read_text())
    segment = spec["observation"]["segments"][-1]
    assert segment["name"] == "command" and segment["units"] == ["m/s", "m/s", "rad/s"]
    assert segment["ranges"] == [list(r) for r in CommandConfig().ranges] and "commands" in spec
    controller, policy = Controller.load(export), load_policy(steer_run)
    assert controller.takes_command
    obs, _ = steer_env.reset(seed=3, options={"command": (0.2, 0.0, 0.3)})
    np.testing.assert_allclose(controller.act(obs), policy(obs), rtol=0, atol=1e-5)
    controller.reset()
    assert controller.set_command((0.2, 0.0, 0.3)) == Command(0.2, 0.0, 0.3) and controller.clipped_commands == 0
    (_, vx_high), (vy_low, _), _ = CommandConfig().ranges
    assert controller.set_command((5.0, -1.0, 0.0)) == Command(vx_high, vy_low, 0.0)
    assert controller.clipped_commands == 1
    readings = controller.readings(obs)
    assert "command" not in readings  # the controller fills the command itself
    controller.set_command((0.2, 0.0, 0.3))
    np.testing.assert_allclose(controller.observation(**readings), obs, atol=1e-6)
    # an export without commands takes none
    plain = Controller.load(export_run(train_tiny("ars", tmp_path / "ars"), tmp_path / "ars-export"))
    assert not plain.takes_command
    with pytest.raises(ValueError, match="trained without commands"):
        plain.set_command((0.1, 0.0, 0.0))


def test_the_controller_steers_its_gait_as_the_simulator_does(steer_run, steer_env, tmp_path):
    controller = Controller.load(export_run(steer_run, tmp_path / "export"))
    policy = load_policy(steer_run)
    obs, _ = steer_env.reset(seed=5)  # commands drawn and resampled by the environment
    np.testing.assert_array_equal(controller.reset(obs[-3:]), steer_env.world.servos.target)
    for _ in range(HORIZON):
        target = controller.step(obs)
        obs, _, terminated, truncated, _ = steer_env.step(policy(obs))
        np.testing.assert_allclose(target, steer_env.world.servos.target, rtol=0, atol=1e-6)
        if terminated or truncated:
            break


def test_a_steering_run_is_tracked_and_walks_through_its_export(steer_run):
    path = track_run(steer_run, seeds=1)
    data = json.loads(path.read_text())
    assert path == tracking_path(steer_run, STEER) and data["summary"]["episodes"] == len(TRACKING_COMMANDS)
    walker = load_walker(steer_run)
    assert walker.takes_command and walker.env_config().commands


def test_a_study_job_of_a_steering_scenario_tracks_and_exports(tmp_path):
    out = tmp_path / "study" / "runs" / "ars" / STEER / "seed0"
    job = Job("ars", STEER, 0, out, 800, 50, 800, 1, 1, (), {"n_delta": 4, "n_top": 2}, shareable=True)
    job = Job(**{**job.__dict__, "tracking": 1})
    assert tracking_for(STEER) > 0 and tracking_for("flat-no-contact") == 0
    execute_job(job)
    assert is_done(job) and is_exported(out) and tracking_path(out, STEER).is_file()


def test_train_steer_and_evaluate_on_the_command_line(tmp_path, capsys):
    from spotbench.cli import main

    run = tmp_path / "ars"
    argv = ["train", "--algo", "ars", "--steer", "--sensing", "no-contact", "--steps", "800", "--horizon", "150"]
    argv += ["--set", "n_delta=2", "--set", "n_top=1", "--workers", "1", "--eval-episodes", "1", "--no-progress"]
    assert main([*argv, "--out", str(run)]) == 0
    assert json.loads((run / "config.json").read_text())["scenario"] == STEER
    assert main(["evaluate", str(run), "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert "turn-left" in out and "against the commanded open-loop gait" in out
    assert (run / "eval" / "open-loop" / tracking_path(run, STEER).name).is_file()
    assert main(["evaluate", str(run), "--engine", "mujoco"]) == 2
    assert "steering run" in capsys.readouterr().err
