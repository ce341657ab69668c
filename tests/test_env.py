"""The Gymnasium environment: spaces, API conformance, clipping and errors, reward terms,
determinism, termination, rendering, physics-step convergence, and the open-loop gait walking."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import spotbench  # noqa: F401  (registers the environment)
from spotbench.envs.config import scenario
from spotbench.envs.rollout import open_loop_policy, run_episode
from spotbench.envs.spot_env import SpotMicroEnv, observation_dim
from spotbench.sim.config import PhysicsConfig

SCENARIOS = [(t, c) for t in ("flat", "rough") for c in (True, False)]


@pytest.mark.parametrize("terrain,contact", SCENARIOS)
def test_registered_env_has_paper_dimensions_and_passes_check_env(terrain, contact):
    env = gym.make("spotbench/SpotMicro-v0", terrain=terrain, contact_sensing=contact, randomize=True)
    try:
        assert env.observation_space.shape == (16 if contact else 12,)
        assert env.action_space.shape == (14,)
        assert env.action_space.low.min() == -1.0 and env.action_space.high.max() == 1.0
        assert env.unwrapped.dt == pytest.approx(0.02)
        check_env(env.unwrapped, skip_render_check=True)
        obs, _ = env.reset(seed=0)
        assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    finally:
        env.close()


def test_joint_observation_option_appends_24_values():
    env = SpotMicroEnv(joint_observations=True)
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (40,) == (observation_dim(True, True),)
    finally:
        env.close()


def test_observation_layout_phases_and_contacts():
    env = SpotMicroEnv(randomize=False)
    try:
        obs, _ = env.reset(seed=0)
        np.testing.assert_allclose(obs[8:12], [0.0, 0.5, 0.5, 0.0])
        readings = [env.step(np.zeros(14))[0] for _ in range(50)]
        # The accelerometer reads specific force: gravity up on average while walking.
        assert np.mean([r[7] for r in readings[10:]]) == pytest.approx(9.81, abs=1.0)
        assert set(np.unique(np.concatenate([r[12:16] for r in readings]))) <= {0.0, 1.0}
    finally:
        env.close()


def _rollout(env: SpotMicroEnv, actions: np.ndarray, seed: int):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(np.concatenate([obs, [r, term, trunc]]))
        if term or trunc:
            break
    return np.concatenate(out)


def test_out_of_range_actions_are_clipped():
    env = SpotMicroEnv()
    try:
        rng = np.random.default_rng(0)
        actions = rng.uniform(-3, 3, size=(20, 14))
        np.testing.assert_array_equal(_rollout(env, actions, 5), _rollout(env, np.clip(actions, -1, 1), 5))
    finally:
        env.close()


def test_non_finite_action_raises_naming_the_index():
    env = SpotMicroEnv()
    try:
        env.reset(seed=0)
        action = np.zeros(14)
        action[7] = np.nan
        with pytest.raises(ValueError, match=r"action\[7\]"):
            env.step(action)
        action[7] = 0.0
        action[3] = np.inf
        with pytest.raises(ValueError, match=r"action\[3\]"):
            env.step(action)
        with pytest.raises(ValueError, match="14 values"):
            env.step(np.zeros(13))
    finally:
        env.close()


def test_same_seed_and_actions_are_deterministic():
    a, b = SpotMicroEnv(terrain="rough"), SpotMicroEnv(terrain="rough")
    try:
        actions = np.random.default_rng(2).uniform(-1, 1, size=(80, 14))
        np.testing.assert_array_equal(_rollout(a, actions, 11), _rollout(b, actions, 11))
        assert not np.array_equal(_rollout(a, actions, 11)[:200], _rollout(b, actions, 12)[:200])
    finally:
        a.close()
        b.close()


def test_robot_spawned_upside_down_terminates_with_fall_penalty():
    env = SpotMicroEnv()
    try:
        env.reset(seed=0, options={"orientation": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 0.3]})
        steps = 0
        term = trunc = False
        while not (term or trunc) and steps < 10:
            _, reward, term, trunc, info = env.step(np.zeros(14))
            steps += 1
        assert term and not trunc and info["fell"] and steps <= 3
        assert info["reward_terms"]["fall"] == -env.config.reward.fall
    finally:
        env.close()


def test_episode_truncates_at_the_horizon():
    env = SpotMicroEnv(config=scenario("flat", horizon=30))
    try:
        env.reset(seed=0)
        for _ in range(30):
            _, _, term, trunc, _ = env.step(np.zeros(14))
        assert trunc and not term
    finally:
        env.close()


def test_rgb_array_rendering_is_headless():
    env = gym.make("spotbench/SpotMicro-v0", render_mode="rgb_array")
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5
    finally:
        env.close()


def test_open_loop_gait_walks_on_flat_ground_with_randomization():
    """Issue 3: 10 of 10 randomized 10 s episodes cover at least 1.5 m without falling."""
    env = SpotMicroEnv(terrain="flat", randomize=True)
    try:
        results = [run_episode(env, open_loop_policy(), seed=s) for s in range(10)]
    finally:
        env.close()
    assert all(not r.fall for r in results)
    assert all(r.distance >= 1.5 for r in results), [round(r.distance, 2) for r in results]
    # No penalty term outweighs the forward term for this gait (how the weights were chosen).
    for r in results:
        assert all(-r.reward_terms[k] < r.reward_terms["forward"] for k in ("posture", "smoothness", "energy", "slip"))


@pytest.mark.slow
def test_physics_step_is_converged():
    """Mean open-loop speed over 5 randomized episodes at dt and dt/4 differ by under 5 %."""
    speeds = []
    for dt in (PhysicsConfig().dt, PhysicsConfig().dt / 4):
        env = SpotMicroEnv(config=scenario("flat", physics=PhysicsConfig(dt=dt)))
        try:
            speeds.append(
                np.mean([run_episode(env, open_loop_policy(), seed=s).mean_forward_velocity for s in range(5)])
            )
        finally:
            env.close()
    assert abs(speeds[0] - speeds[1]) / speeds[1] < 0.05, speeds


def test_gymnasium_conventions_and_another_librarys_entry_point():
    """What RL Zoo and other libraries rely on: the registered horizon, render_fps from the
    control period, the same info keys from reset as from step, one way to configure; and SB3
    building its own vectorised env from the registered id (rl_zoo3 itself would add optuna,
    huggingface_hub and a dozen more packages to the pins)."""
    from stable_baselines3 import PPO

    env = gym.make("spotbench/SpotMicro-v0")
    try:
        assert env.spec.max_episode_steps == scenario("flat").horizon == 500
        assert env.metadata["render_fps"] == round(1 / env.unwrapped.config.control_dt) == 50
        _, reset_info = env.reset(seed=0)
        _, _, _, _, step_info = env.step(env.action_space.sample())
        assert reset_info.keys() == step_info.keys()
        assert reset_info["metrics"].keys() == step_info["metrics"].keys()
        assert reset_info["reward_terms"].keys() == step_info["reward_terms"].keys()
    finally:
        env.close()
    with pytest.raises(ValueError, match="not both"):
        SpotMicroEnv(terrain="rough", config=scenario("flat"))
    model = PPO("MlpPolicy", "spotbench/SpotMicro-v0", n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    assert model.num_timesteps >= 128
    model.get_env().close()


def test_the_env_applies_the_filtered_action():
    """The energy term and the last-action observation see what reached the gait: the low-passed
    action, which starts from the open-loop gait's zero at every reset."""
    env = SpotMicroEnv(last_action_observation=True)
    try:
        for _ in range(2):
            env.reset(seed=0)
            obs, _, _, _, info = env.step(np.ones(14))
            alpha = env.action_filter.alpha
            np.testing.assert_allclose(obs[-14:], alpha)
            assert info["metrics"]["action_sq"] == pytest.approx(14 * alpha**2)
    finally:
        env.close()


def test_with_commands_reset_and_step_infos_share_their_keys_and_carry_the_command():
    env = gym.make("spotbench/SpotMicro-v0", commands=True)
    try:
        obs, reset_info = env.reset(seed=0)
        _, _, _, _, step_info = env.step(env.action_space.sample())
        assert reset_info.keys() == step_info.keys() and "command" in step_info
        assert reset_info["metrics"].keys() == step_info["metrics"].keys()
        assert reset_info["reward_terms"].keys() == step_info["reward_terms"].keys()
        assert obs.shape == (19,)
    finally:
        env.close()
