"""The MuJoCo engine behind the same environment (spotbench.sim.mujoco_world): the model generated
from spec and checked against it and against PyBullet's, the same servo chip and randomization
read back from the MuJoCo model, the same ground, reproducible episodes, Gymnasium's checker, and
PyBullet, the default, unchanged bit for bit."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import spotbench  # noqa: F401  (registers the environment)
from spotbench.envs.config import EnvConfig
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.robot import kinematics, spec
from spotbench.sim.config import PhysicsConfig, TerrainConfig
from spotbench.sim.engine import make_world
from spotbench.sim.step_response import StepResponse, held_world, step_response

mujoco = pytest.importorskip("mujoco")

from spotbench.sim.mujoco_world import MujocoWorld, link_keys  # noqa: E402

PYBULLET_FINGERPRINT = "fc97ad20a58beef9"
"""spotbench.train.fingerprint's env fingerprint of the default (PyBullet) environment, recorded
from the code before the MuJoCo engine was added: seeded open-loop episodes on flat and rough
ground, observations, rewards, reward terms and ends. Adding an engine must not move it."""


@pytest.fixture
def mj_world():
    made: list[MujocoWorld] = []

    def make(kind: str = "flat", fixed_base: float | None = None) -> MujocoWorld:
        world = MujocoWorld(TerrainConfig(kind=kind), PhysicsConfig(), fixed_base=fixed_base)
        made.append(world)
        return world

    yield make
    for world in made:
        world.close()


def test_pybullet_stays_the_default_and_its_episodes_are_unchanged_bit_for_bit():
    from spotbench.train.fingerprint import compute_env_fingerprint

    assert EnvConfig().engine == "pybullet"
    assert compute_env_fingerprint() == PYBULLET_FINGERPRINT


def test_an_unknown_engine_is_refused_by_name():
    with pytest.raises(ValueError, match="'bullet3'"):
        EnvConfig(engine="bullet3")


def test_without_mujoco_the_engine_fails_in_one_line_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ModuleNotFoundError, match=r"extra \[sim\]") as info:
        make_world("mujoco", TerrainConfig(), PhysicsConfig())
    assert "\n" not in str(info.value) and info.value.name == "mujoco"


def test_the_model_is_the_urdf_of_spec_with_free_base_armature_and_motor(mj_world, world_factory):
    world = mj_world()
    m = world.model
    bullet = world_factory()
    assert world.links == bullet.links and world.foot_links == bullet.foot_links
    for key, mass in bullet.nominal_masses.items():
        assert world.nominal_masses[key] == pytest.approx(mass, rel=1e-9)
    assert sum(world.nominal_masses.values()) == pytest.approx(spec.TOTAL_MASS)
    base = world._body[-1]
    np.testing.assert_allclose(
        sorted(m.body_inertia[base]), sorted(spec.box_inertia(spec.BODY_MASS, spec.BODY_SIZE)), rtol=1e-6
    )
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and m.nv == 6 + spec.NUM_JOINTS
    np.testing.assert_allclose(m.jnt_range[world.joint_ids, 0], spec.JOINT_LIMITS_LOWER)
    np.testing.assert_allclose(m.jnt_range[world.joint_ids, 1], spec.JOINT_LIMITS_UPPER)
    np.testing.assert_allclose(m.dof_armature[world._dadr], spec.SERVO.armature)
    for leg in range(len(spec.LEG_NAMES)):
        shoulder = world._body[link_keys()[1 + 4 * leg][0]]
        np.testing.assert_allclose(m.body_pos[shoulder], spec.hip_position(leg), atol=1e-12)
        foot_geom = world._foot_geom[leg]
        assert m.geom_type[foot_geom] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_size[foot_geom][0] == pytest.approx(spec.FOOT_RADIUS)
    # The same forward kinematics as spec: the stand pose puts each foot where the IK says.
    world.reset_robot(np.zeros(3), np.array([0, 0, 0, 1.0]), kinematics.stand_angles())
    feet = world.foot_positions()
    expected = kinematics.hip_to_body(kinematics.stand_feet())
    np.testing.assert_allclose(feet, expected, atol=1e-9)
    # The motor: affine in the duty and the speed, clamped at the stall torque (the current limit).
    stall = spec.SERVO.stall_torque_at(spec.NOMINAL_BATTERY_VOLTAGE)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], stall)
    np.testing.assert_allclose(m.actuator_biasprm[:, 2], -stall / spec.SERVO.no_load_speed_at(7.4))
    np.testing.assert_allclose(m.actuator_forcerange, [[-stall, stall]] * spec.NUM_JOINTS)
    # Robot geoms touch the ground only, never each other (PyBullet: no self-collision).
    robot = m.geom_bodyid != 0
    assert not np.any(m.geom_contype[robot] & m.geom_conaffinity[robot])


def test_each_draw_is_applied_and_read_back_from_the_mujoco_model():
    bullet = SpotMicroEnv(randomize=True)
    env = SpotMicroEnv(randomize=True, engine="mujoco")
    try:
        m, world = env.world.model, env.world
        draws = []
        for seed in range(3):
            bullet.reset(seed=seed)
            env.reset(seed=seed)
            draw = env.physics_params()
            assert draw == bullet.physics_params(), "one seed draws the same physics in both engines"
            draws.append(draw)
            for key, mass in draw["link_masses"].items():
                assert m.body_mass[world._body[key]] == mass
            for key, mu in draw["foot_friction"].items():
                assert m.geom_friction[world._foot_geom[world.foot_links.index(key)], 0] == mu
            stall = spec.SERVO.stall_torque_at(draw["battery_voltage"])
            emf = stall / spec.SERVO.no_load_speed_at(draw["battery_voltage"])
            np.testing.assert_allclose(m.actuator_gainprm[:, 0], stall)
            np.testing.assert_allclose(m.actuator_biasprm[:, 2], -emf)
            np.testing.assert_allclose(m.actuator_forcerange[:, 1], stall)
            np.testing.assert_allclose(m.dof_damping[world._dadr], draw["motor_damping"])
        assert len({d["battery_voltage"] for d in draws}) == 3
    finally:
        env.close()
        bullet.close()


def _rollout(env: SpotMicroEnv, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(np.zeros(14))
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_episode_depends_only_on_its_seed(terrain):
    fresh = SpotMicroEnv(terrain=terrain, engine="mujoco")
    used = SpotMicroEnv(terrain=terrain, engine="mujoco")
    try:
        _rollout(used, 99, 120)
        obs_a, rew_a = _rollout(fresh, 3, 60)
        obs_b, rew_b = _rollout(used, 3, 60)
        assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)
    finally:
        fresh.close()
        used.close()


def test_gymnasium_make_and_check_env():
    env = gym.make("spotbench/SpotMicro-v0", engine="mujoco", terrain="rough")
    try:
        assert env.unwrapped.world.engine == "mujoco"
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_the_rough_ground_is_the_same_heights_as_pybullets():
    bullet = SpotMicroEnv(terrain="rough")
    env = SpotMicroEnv(terrain="rough", engine="mujoco")
    try:
        bullet.reset(seed=5)
        env.reset(seed=5)
        ground = env.world.terrain
        assert np.array_equal(ground.heights, bullet.world.terrain.heights)
        m, d = env.world.model, env.world.data
        geom = np.zeros(1, dtype=np.int32)
        cell = ground.config.cell_size
        for i, j in [(3, 4), (40, 10), (90, 45), (120, 20)]:
            x, y = ground.START_X + i * cell, (j - 0.5 * (ground.cols - 1)) * cell
            down = mujoco.mj_ray(m, d, np.array([x, y, 1.0]), np.array([0, 0, -1.0]), None, 1, -1, geom)
            assert geom[0] == ground.geom and 1.0 - down == pytest.approx(ground.heights[j, i], abs=1e-9)
    finally:
        env.close()
        bullet.close()


def test_standing_robot_presses_all_four_feet_and_does_not_slip():
    env = SpotMicroEnv(engine="mujoco", randomize=False)
    try:
        env.reset(seed=0)
        world = env.world
        world.command(world.servos.target)
        for _ in range(25):
            world.step(20)
        state = world.state()
        assert state.foot_contact.all() and not state.body_contact
        assert state.foot_slip.max() < 1e-3
        assert state.position[2] == pytest.approx(spec.STAND_FOOT_HEIGHT + spec.FOOT_RADIUS, abs=0.01)
    finally:
        env.close()


STEPS = [(0, 0.2), (1, 0.5), (2, -0.8)]
"""(joint, step in rad): the FL abduction, hip and knee, each saturating the servo."""


@pytest.mark.parametrize(("joint", "step"), STEPS)
def test_the_same_servo_gives_pybullets_step_response_where_the_armature_sits_alike(joint, step):
    """The servo chip and the motor line are the same: with the armature placed as PyBullet must
    place it (on the child links), MuJoCo's rise time and overshoot are within 10 % of PyBullet's.
    With the exact joint armature (MuJoCo's default), the knee, whose child carries no other
    servo's rotor, stays within 10 %; the hip and abduction rise up to 15 % faster, since PyBullet's
    emulation makes them also swing the knee's rotor inertia (docs/simulator.md)."""

    def measured(engine: str, armature_on_links: bool = False) -> StepResponse:
        world = held_world(engine, armature_on_links)
        try:
            return step_response(world, joint, step)
        finally:
            world.close()

    bullet, emulated, exact = measured("pybullet"), measured("mujoco", True), measured("mujoco")
    assert emulated.rise_s == pytest.approx(bullet.rise_s, rel=0.1)
    assert emulated.overshoot == pytest.approx(bullet.overshoot, rel=0.1, abs=0.01)
    if joint == 2:
        assert exact.rise_s == pytest.approx(bullet.rise_s, rel=0.1)
        assert exact.overshoot == pytest.approx(bullet.overshoot, abs=0.02)
    else:
        assert 0.8 * bullet.rise_s < exact.rise_s < bullet.rise_s


SMOKE = {
    "ars": ({"n_delta": 2, "n_top": 1}, 160),
    "sac": ({"learning_starts": 100, "buffer_size": 2000, "checkpoint_every": 400}, 300),
    "ppo": ({"rollout_length": 128, "batch_size": 64}, 256),
}


@pytest.mark.parametrize("algo", sorted(SMOKE))
def test_each_algorithm_trains_a_few_hundred_steps_in_mujoco(tmp_path, algo):
    from spotbench.fileio import read_json
    from spotbench.train.rundir import RunDir
    from spotbench.train.runner import train

    overrides, steps = SMOKE[algo]
    run = train(
        algo,
        "flat-contact",
        0,
        steps,
        tmp_path / algo,
        workers=1,
        eval_every=steps,
        eval_episodes=1,
        horizon=20,
        hyperparams=overrides,
        env_overrides={"engine": "mujoco"},
        progress=False,
    )
    config = read_json(run / "config.json")
    assert config["env"]["engine"] == "mujoco"
    assert RunDir(run).state() == "finished"


def test_bench_times_both_engines_side_by_side(capsys):
    import json

    from spotbench.cli import main

    assert main(["bench", "--engine", "pybullet", "mujoco", "--terrains", "flat", "--steps", "40", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["engine"] for r in rows] == ["pybullet", "mujoco"]
    assert all(r["env_steps_per_s"] > 0 and 0.0 < r["physics_share"] < 1.0 for r in rows)
    assert all(0.0 < r["chip_share"] < 1.0 - r["physics_share"] for r in rows)
