"""Steering (issue 41): the environment with velocity commands, its scenarios, its sampling and
reward, the open-loop steered gait walking where it is told in PyBullet, and `spotbench walk
--command/--commands`. Real environments, no mocks."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import spotbench  # noqa: F401  (registers the environment)
from spotbench.envs.commands import CommandSchedule, sample_command
from spotbench.envs.config import (
    COMMAND_METRICS,
    COMMAND_REWARD_TERMS,
    CommandConfig,
    EnvConfig,
    env_config_for,
    scenario,
)
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.gait.bezier import BezierGait
from spotbench.gait.command import Command
from spotbench.scenarios import (
    condition_name,
    evaluation_conditions,
    is_steering,
    other_terrain,
    paper_order,
    parse_scenario,
    scenario_name,
)

ZERO = np.zeros(14)


def _env(seconds: float = 10.0, **overrides) -> SpotMicroEnv:
    return SpotMicroEnv(config=scenario("flat", commands=True, horizon=int(round(seconds / 0.02)), **overrides))


def test_steering_scenarios_are_named_parsed_and_configured():
    assert scenario_name("flat", "no-contact", steer=True) == "flat-no-contact-steer"
    assert parse_scenario("flat-no-contact-steer") == ("flat", "no-contact")  # two values, as every caller takes
    assert is_steering("rough-contact-steer") and not is_steering("rough-contact")
    for bad in ("flat-steer", "flat-contact-steering", "steer", "flat-no-contact-steer-steer"):
        with pytest.raises(ValueError, match="unknown scenario"):
            parse_scenario(bad)
    assert other_terrain("flat") == "rough" and other_terrain("flat-contact-steer") == "rough-contact-steer"
    assert condition_name("rough", "contact", False, steer=True) == "rough-contact-steer-nominal"
    conditions = [c.name for c in evaluation_conditions("flat-no-contact-steer")]
    assert conditions == [
        "flat-no-contact-steer-randomized",
        "flat-no-contact-steer-nominal",
        "rough-no-contact-steer-randomized",
    ]
    assert evaluation_conditions("flat-contact")[2] == ("rough", "contact", True, False)  # the paper's: unchanged
    assert evaluation_conditions("flat-contact")[2].name == "rough-contact-randomized"
    names = ["rough-contact-steer", "rough-no-contact", "flat-contact-steer", "flat-contact"]
    assert sorted(names, key=paper_order) == [
        "flat-contact",
        "rough-no-contact",
        "flat-contact-steer",
        "rough-contact-steer",
    ]
    config = env_config_for("flat-no-contact-steer")
    assert config.commands and not config.contact_sensing and config.terrain.kind == "flat"
    assert not env_config_for("flat-no-contact").commands


def test_impossible_command_configs_are_refused_with_a_clear_message():
    for bad, message in (
        ({"vx_range": (0.3, 0.1)}, "low <= high"),
        ({"vx_range": (-0.1, 0.5)}, "beyond what the gait can be steered to"),
        ({"wz_range": (-3.0, 3.0)}, "wz_range"),
        ({"stand_probability": 0.6, "turn_probability": 0.5}, "sum <= 1"),
        ({"wz_range": (0.0, 0.0)}, "needs a yaw range"),
        ({"sigma_xy": 0.0}, "sigma"),
        ({"resample_interval": 0.005}, "shorter than one control step"),
        ({"resample_interval": -1.0}, "positive seconds"),
    ):
        with pytest.raises(ValueError, match=message):
            EnvConfig(commands=True, command_config=CommandConfig(**bad))
    EnvConfig(command_config=CommandConfig(vx_range=(-0.1, 0.5)))  # commands off: not read, not refused


def test_the_commands_env_is_registered_and_observes_the_command_last():
    env = gym.make("spotbench/SpotMicro-v0", commands=True, contact_sensing=False, last_action_observation=True)
    try:
        space = env.observation_space
        assert space.shape == (12 + 14 + 3,)
        ranges = CommandConfig().ranges
        np.testing.assert_array_equal(space.low[-3:], np.float32([r[0] for r in ranges]))
        np.testing.assert_array_equal(space.high[-3:], np.float32([r[1] for r in ranges]))
        obs, info = env.reset(seed=0, options={"command": (0.1, -0.05, 0.4)})
        np.testing.assert_allclose(obs[-3:], [0.1, -0.05, 0.4], rtol=1e-6)
        assert info["command"] == Command(0.1, -0.05, 0.4)
        obs, _, _, _, info = env.step(ZERO)
        np.testing.assert_allclose(obs[-3:], [0.1, -0.05, 0.4], rtol=1e-6)
        np.testing.assert_array_equal(obs[-17:-3], env.unwrapped.action_filter.state.astype(np.float32))
        assert set(COMMAND_METRICS) <= set(info["metrics"])
    finally:
        env.close()


def test_turning_commands_on_changes_nothing_else_of_an_episode():
    """The same terrain, physics draw and sensor noise per seed: the command's own generator."""
    off, on = SpotMicroEnv(terrain="rough"), SpotMicroEnv(terrain="rough", commands=True)
    try:
        for seed in (3, 4):
            obs_off, _ = off.reset(seed=seed)
            obs_on, info = on.reset(seed=seed)
            np.testing.assert_array_equal(obs_on[:-3], obs_off)
            assert on.physics_params() == off.physics_params()
            np.testing.assert_array_equal(on.world.terrain.heights, off.world.terrain.heights)
    finally:
        off.close()
        on.close()
    schedule = CommandSchedule(CommandConfig(), BezierGait().limits, 0.02)
    assert info["command"] == schedule.reset(seed=4)  # drawn from its own stream (COMMAND_STREAM, seed)


def test_a_reset_option_holds_the_command_for_the_whole_episode_and_set_command_changes_it():
    env = _env(seconds=12.0)
    try:
        obs, _ = env.reset(seed=1, options={"command": (0.2, 0.0, 0.0)})
        seen = set()
        for _ in range(600):
            obs, _, terminated, truncated, info = env.step(ZERO)
            seen.add(tuple(obs[-3:].tolist()))
            assert info["command"] == Command(0.2, 0.0, 0.0)
        assert seen == {(np.float32(0.2).item(), 0.0, 0.0)} and truncated and not terminated
        env.reset(seed=1)
        env.set_command((0.0, 0.0, -0.5))
        assert env.command == Command(0.0, 0.0, -0.5) and env.gait.command == Command(0.0, 0.0, -0.5)
        for _ in range(300):  # past the 5 s resampling: a set command holds until the next reset
            obs, *_ = env.step(ZERO)
        np.testing.assert_allclose(obs[-3:], [0.0, 0.0, -0.5])
        with pytest.raises(ValueError, match="finite"):
            env.set_command((0.0, math.nan, 0.0))
    finally:
        env.close()
    plain = SpotMicroEnv()
    try:
        with pytest.raises(ValueError, match="commands=True"):
            plain.set_command((0.1, 0.0, 0.0))
        with pytest.raises(ValueError, match="commands=True"):
            plain.reset(seed=0, options={"command": (0.1, 0.0, 0.0)})
        assert plain.command is None
    finally:
        plain.close()


def test_commands_are_resampled_at_the_stated_interval():
    interval = 0.2
    env = _env(seconds=2.0, command_config=CommandConfig(resample_interval=interval))
    try:
        obs, _ = env.reset(seed=5)
        changes, previous = [], obs[-3:].copy()
        for step in range(1, 101):
            obs, *_ = env.step(ZERO)
            if not np.array_equal(obs[-3:], previous):
                changes.append(step)
            previous = obs[-3:].copy()
        assert changes and all(step % 10 == 0 for step in changes) and len(changes) >= 6
    finally:
        env.close()
    once = CommandSchedule(CommandConfig(resample_interval=None), BezierGait().limits, 0.02)
    first = once.reset(seed=2)
    assert not any(once.after_step() for _ in range(2000)) and once.command == first


def test_samples_include_standing_and_turning_in_place_in_their_stated_shares():
    config, limits = CommandConfig(), BezierGait().limits
    rng = np.random.default_rng(0)
    samples = [sample_command(config, limits, rng) for _ in range(4000)]
    stand = np.mean([c == Command() for c in samples])
    turn = np.mean([c.vx == 0.0 and c.vy == 0.0 and c.wz != 0.0 for c in samples])
    assert stand == pytest.approx(config.stand_probability, abs=0.02)
    assert turn == pytest.approx(config.turn_probability, abs=0.02)
    values = np.array(samples)
    for k, (low, high) in enumerate(config.ranges):
        assert low <= values[:, k].min() and values[:, k].max() <= high
        assert values[:, k].min() < low + 0.1 * (high - low) and values[:, k].max() > high - 0.1 * (high - low)
    assert all(limits.scale(c) == pytest.approx(1.0) for c in samples)  # inside what the gait can do
    env = _env()
    try:  # and the environment's own draws, over many seeds
        firsts = [env.reset(seed=s)[1]["command"] for s in range(120)]
    finally:
        env.close()
    assert any(c == Command() for c in firsts) and any(c.vx == c.vy == 0.0 != c.wz for c in firsts)


def test_the_reward_tracks_the_command_instead_of_eq5s_forward_term():
    env = _env()
    try:
        _, info = env.reset(seed=0, options={"command": (0.2, 0.0, 0.3)})
        assert tuple(info["reward_terms"]) == COMMAND_REWARD_TERMS and "forward" not in info["reward_terms"]
        config = env.config.command_config
        for _ in range(60):
            _, reward, _, _, info = env.step(ZERO)
        m, terms = info["metrics"], info["reward_terms"]
        assert reward == pytest.approx(sum(terms.values()))
        assert m["vx_error"] == pytest.approx(m["vx"] - 0.2) and m["wz_error"] == pytest.approx(m["wz"] - 0.3)
        assert (m["command_vx"], m["command_vy"], m["command_wz"]) == (0.2, 0.0, 0.3)
        expected = config.tracking_xy * math.exp(-(m["vx_error"] ** 2 + m["vy_error"] ** 2) / config.sigma_xy)
        assert terms["tracking_xy"] == pytest.approx(expected)
        assert terms["tracking_yaw"] == pytest.approx(
            config.tracking_yaw * math.exp(-(m["wz_error"] ** 2) / config.sigma_yaw)
        )
        assert terms["posture"] == pytest.approx(-env.config.reward.posture * m["tilt"])
        _, info = env.reset(seed=0, options={"command": (0.0, 0.0, 0.0)})
        for _ in range(50):
            _, reward, _, _, info = env.step(ZERO)
        assert reward == pytest.approx(config.tracking_xy + config.tracking_yaw, abs=0.01)  # standing still, as told
    finally:
        env.close()


def _heading(env: SpotMicroEnv) -> float:
    r = env.world.state().rotation
    return math.atan2(r[1, 0], r[0, 0])


def _walk(command: tuple[float, float, float], seconds: float = 5.0, seed: int = 0) -> tuple[np.ndarray, float, list]:
    """Open-loop (zero action) for `seconds` under `command` on randomized flat ground: the
    displacement (world), the heading turned (unwrapped, rad) and the per-step achieved vx, vy, wz."""
    env = _env(seconds)
    try:
        env.reset(seed=seed, options={"command": command})
        start, heading, turned, achieved = env.world.state().position[:2].copy(), _heading(env), 0.0, []
        while True:
            _, _, terminated, truncated, info = env.step(ZERO)
            now = _heading(env)
            turned += (now - heading + math.pi) % (2 * math.pi) - math.pi
            heading = now
            achieved.append((info["metrics"]["vx"], info["metrics"]["vy"], info["metrics"]["wz"]))
            if terminated or truncated:
                assert not info["fell"]
                return env.world.state().position[:2] - start, turned, achieved
    finally:
        env.close()


def test_the_open_loop_gait_turns_in_place_counter_clockwise_when_told():
    """+0.6 rad/s in place for 5 s: at least 80 % of the 3 rad asked (the envelope: 95 % of 0.5
    rad/s on flat ground; spot_mini_mini's gait reached 22 %), staying within 15 cm of its spot."""
    moved, turned, _ = _walk((0.0, 0.0, 0.6))
    assert turned >= 0.8 * 0.6 * 5.0 and np.linalg.norm(moved) < 0.15
    _, turned_back, _ = _walk((0.0, 0.0, -0.6))
    assert turned_back <= -0.8 * 0.6 * 5.0


def test_the_open_loop_gait_walks_sideways_and_forward_when_told():
    moved, turned, _ = _walk((0.0, 0.1, 0.0))
    # to the left (+y), 70 % of the 0.5 m asked; the envelope's drift of -0.02 m/s along x stays small
    assert moved[1] >= 0.7 * 0.1 * 5.0 and abs(moved[0]) < 0.4 * moved[1] and abs(turned) < 0.3
    _, _, achieved = _walk((0.2, 0.0, 0.0))
    vx = np.mean([a[0] for a in achieved[100:]])  # after 2 s
    assert vx == pytest.approx(0.2, abs=0.03)


def test_check_env_and_sb3s_check_env_pass_with_commands():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = SpotMicroEnv(terrain="rough", commands=True)
    try:
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    finally:
        env.close()


def test_rough_ground_ends_a_steered_episode_at_its_edge_without_a_fall():
    env = SpotMicroEnv(config=scenario("rough", commands=True, horizon=50))
    try:
        env.reset(seed=0, options={"position": [0.0, 1.3, 0.25]})
        _, _, terminated, truncated, info = env.step(ZERO)
        assert truncated and not terminated and not info["fell"]
    finally:
        env.close()


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "spotbench.cli", *args], capture_output=True, text=True, timeout=300)


def test_walk_follows_a_timed_command_sequence_and_reports_what_it_achieved():
    out = _cli("walk", "--commands", "0.2,0,0@0 0,0,0.8@2", "--seconds", "4", "--episodes", "1", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    first, second = result["commands"]
    assert first["command"] == [0.2, 0.0, 0.0] and second["start"] == 2.0
    assert first["achieved"]["vx"] == pytest.approx(0.2, abs=0.05)
    assert second["achieved"]["wz"] == pytest.approx(0.8, abs=0.2) and abs(second["achieved"]["vx"]) < 0.05
    assert set(result["reward_terms"]) == set(COMMAND_REWARD_TERMS)
    table = _cli("walk", "--command=-0.1,0,0", "--seconds", "2", "--episodes", "1")
    assert table.returncode == 0 and "-0.1,0,0" in table.stdout and "achieved body velocity" in table.stdout


@pytest.mark.parametrize(
    "args,message",
    [
        (["--command", "0.1,0"], "--command: command '0.1,0' is not VX,VY,WZ"),
        (["--command", "0.1,0,0", "--commands", "0,0,0@0"], "--command and --commands: give one"),
        (["--commands", "0.1,0,0@0 0,0,0@5 0,0,0@4"], "out of time order"),
        (["--commands", "0.1,0,0@2"], "must start at 0 s"),
        (["--commands", "0.1,0,0@0 0,0,0@30"], "not before the 10 s episode ends"),
    ],
)
def test_walks_bad_commands_are_one_line_errors(args, message):
    out = _cli("walk", *args)
    lines = [line for line in out.stderr.splitlines() if not line.startswith("pybullet build time")]
    assert out.returncode == 2 and len(lines) == 1 and message in lines[0], out.stderr


def test_the_schedule_helper_sets_the_command_at_its_step():
    from spotbench.evaluate.watch import scheduled

    env = _env(seconds=1.0)
    try:
        schedule = [(0.0, Command(0.1, 0.0, 0.0)), (0.3, Command(0.0, 0.0, 0.5))]
        seen: list[np.ndarray] = []

        def policy(obs: np.ndarray) -> np.ndarray:
            seen.append(obs[-3:].copy())
            return ZERO

        act = scheduled(env, policy, schedule)
        obs, _ = env.reset(seed=0, options={"command": schedule[0][1]})
        for _ in range(20):
            obs, _, _, _, info = env.step(act(obs))
        assert [tuple(np.round(s, 6)) for s in (seen[14], seen[15])] == [(0.1, 0.0, 0.0), (0.0, 0.0, 0.5)]
        assert info["command"] == Command(0.0, 0.0, 0.5) and env.gait.command == Command(0.0, 0.0, 0.5)
    finally:
        env.close()


def test_commands_work_in_mujoco_too():
    env = SpotMicroEnv(config=replace(scenario("flat", commands=True, horizon=150), engine="mujoco"))
    try:
        env.reset(seed=0, options={"command": (0.0, 0.0, 0.6)})
        wz = [env.step(ZERO)[4]["metrics"]["wz"] for _ in range(150)]
    finally:
        env.close()
    assert np.mean(wz[50:]) > 0.3
