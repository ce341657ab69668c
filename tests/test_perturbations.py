"""The stress perturbations (spotbench.sim.perturbations, spotbench.envs.delays) change the real
simulation by the stated amount, in both engines where they touch the physics, and leave every
other draw of the episode (terrain, physics, noise) as it was."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as pb
import pytest

from spotbench.envs.config import EnvConfig, scenario
from spotbench.envs.spot_env import IMU_DIM, SpotMicroEnv
from spotbench.gait.bezier import NUM_LEGS
from spotbench.robot import spec
from spotbench.robot.kinematics import stand_angles
from spotbench.sim.perturbations import PerturbationConfig, Pushes
from spotbench.sim.sensors import NoiseConfig

SEED = 7


def _env(
    engine: str = "pybullet", terrain: str = "flat", noise: NoiseConfig | None = None, **perturbed
) -> SpotMicroEnv:
    config = scenario(terrain, engine=engine, perturbations=PerturbationConfig(**perturbed))
    if noise is not None:
        config = replace(config, noise=noise)
    return SpotMicroEnv(config=config)


def _observations(env: SpotMicroEnv, steps: int, seed: int = SEED) -> list[np.ndarray]:
    """The reset observation and `steps` more under the zero action (whose trajectory no observation
    changes)."""
    obs = [env.reset(seed=seed)[0]]
    zero = np.zeros(env.action_space.shape)
    obs += [env.step(zero)[0] for _ in range(steps)]
    env.close()
    return obs


def _needs(engine: str) -> None:
    if engine == "mujoco":
        pytest.importorskip("mujoco")


def test_defaults_are_off_and_a_perturbation_leaves_the_episodes_draws_alone():
    assert EnvConfig().perturbations == PerturbationConfig() and PerturbationConfig().changed() == {}
    assert PerturbationConfig(push_impulse=1.0).changed() == {"push_impulse": 1.0}
    plain, pushed = _env(terrain="rough"), _env(terrain="rough", push_impulse=2.0, dropout_probability=0.5)
    for env in (plain, pushed):
        env.reset(seed=SEED)
    assert plain.physics_params() == pushed.physics_params()  # pushes draw from a generator of their own
    np.testing.assert_array_equal(plain.world.terrain.heights, pushed.world.terrain.heights)
    for env in (plain, pushed):
        env.close()
    with pytest.raises(ValueError, match="observation_delay"):
        PerturbationConfig(observation_delay=-1)


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_a_payload_adds_its_mass_to_the_body_and_friction_and_battery_overrides_land(engine):
    _needs(engine)
    plain, loaded = _env(engine), _env(engine, payload_mass=0.5, foot_friction=0.3, battery_voltage=5.8)
    for env in (plain, loaded):
        env.reset(seed=SEED)
    p, q = plain.physics_params(), loaded.physics_params()
    assert q["link_masses"][-1] == pytest.approx(p["link_masses"][-1] + 0.5)
    assert {k: v for k, v in q["link_masses"].items() if k != -1} == {
        k: v for k, v in p["link_masses"].items() if k != -1
    }
    assert set(q["foot_friction"].values()) == {0.3} and q["battery_voltage"] == 5.8
    world = loaded.world
    if engine == "pybullet":
        masses = [pb.getDynamicsInfo(world.robot, link, physicsClientId=world.client)[0] for link in world.links]
        frictions = [pb.getDynamicsInfo(world.robot, f, physicsClientId=world.client)[1] for f in world.foot_links]
    else:
        masses = list(world.model.body_mass[list(world._body.values())])
        frictions = list(world.model.geom_friction[world._foot_geom, 0])
    assert sum(masses) == pytest.approx(sum(p["link_masses"].values()) + 0.5)
    assert frictions == pytest.approx([0.3] * 4)
    assert world.servos.voltage == 5.8
    assert world.servos.stall_torque == pytest.approx(spec.SERVO.stall_torque_at(5.8))
    for env in (plain, loaded):
        env.close()


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_weaker_servos_deliver_that_share_of_the_datasheets_torque(engine):
    _needs(engine)
    env = _env(engine, torque_scale=0.4, battery_voltage=7.4)
    env.reset(seed=SEED)
    stall = 0.4 * spec.SERVO.stall_torque_at(7.4)
    assert env.world.servos.stall_torque == pytest.approx(stall)
    if engine == "mujoco":
        np.testing.assert_allclose(env.world.model.actuator_forcerange, [[-stall, stall]] * spec.NUM_JOINTS)
    peak = 0.0
    for _ in range(15):
        env.step(np.ones(env.action_space.shape))
        peak = max(peak, float(np.abs(env.world.servos.drive).max()))
    assert stall * 0.9 < peak <= stall + 1e-9  # it saturates, at the weaker limit
    env.close()


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_action_latency_delays_what_the_servos_receive_by_exactly_that_many_steps(engine):
    _needs(engine)
    actions = np.random.default_rng(3).uniform(-1, 1, (12, 14))

    def received(latency: int) -> tuple[list[np.ndarray], np.ndarray]:
        env = _env(engine, action_latency=latency)
        env.reset(seed=SEED)
        got: list[np.ndarray] = []
        command = env.world.servos.command
        env.world.servos.command = lambda target: (got.append(np.array(target)), command(target))[1]
        pose = env.world.servos.target.copy()
        for a in actions:
            env.step(a)
        env.close()
        return got, pose

    base, _ = received(0)
    for latency in (1, 3):
        late, pose = received(latency)
        for t in range(latency):
            np.testing.assert_array_equal(late[t], pose)  # the servos hold the reset pose meanwhile
        for t in range(latency, len(actions)):
            np.testing.assert_array_equal(late[t], base[t - latency])


def _momentum(world) -> np.ndarray:
    """The whole robot's linear momentum (kg·m/s)."""
    if world.engine == "mujoco":
        import mujoco

        mujoco.mj_forward(world.model, world.data)
        mujoco.mj_subtreeVel(world.model, world.data)
        return world.model.body_subtreemass[world.robot] * world.data.subtree_linvel[world.robot].copy()
    c = world.client
    base = pb.getDynamicsInfo(world.robot, -1, physicsClientId=c)[0] * np.array(
        pb.getBaseVelocity(world.robot, physicsClientId=c)[0]
    )
    links = [link for link in world.links if link != -1]
    states = pb.getLinkStates(world.robot, links, computeLinkVelocity=1, physicsClientId=c)
    masses = [pb.getDynamicsInfo(world.robot, link, physicsClientId=c)[0] for link in links]
    return base + sum(m * np.array(s[6]) for m, s in zip(masses, states))


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_a_push_changes_the_robots_momentum_by_its_impulse(engine):
    _needs(engine)
    env = _env(engine)
    env.reset(seed=SEED)
    world, impulse = env.world, np.array([0.0, 1.5, 0.0])

    def change(push: bool) -> np.ndarray:
        world.reset_robot(np.array([0.0, 0.0, 50.0]), np.array([0.0, 0.0, 0.0, 1.0]), stand_angles())
        before = _momentum(world)
        if push:
            world.push(impulse)
        world.step(env.config.substeps)
        return _momentum(world) - before

    np.testing.assert_allclose(change(True) - change(False), impulse, atol=2e-3)
    env.close()


def test_pushes_come_every_two_to_four_seconds_to_either_side():
    pushes = Pushes(PerturbationConfig(push_impulse=2.0))
    pushes.reset(np.random.default_rng(0))
    times = [t * 0.02 for t in range(5000) if pushes.advance(0.02) is not None]
    gaps = np.diff([0.0, *times])
    assert 2.0 - 0.02 <= gaps.min() and gaps.max() <= 4.0 + 0.02 and len(times) > 20
    pushes.reset(np.random.default_rng(0))
    sides = {float(np.sign(p[1])) for p in (pushes.advance(0.02) for _ in range(5000)) if p is not None}
    assert sides == {-1.0, 1.0}


def test_imu_noise_scales_by_its_factor_and_the_contacts_do_not():
    truth = _observations(_env(noise=NoiseConfig.ideal()), 0)[0]
    once, four = (_observations(_env(imu_noise_scale=k), 0)[0] for k in (1.0, 4.0))
    np.testing.assert_allclose(four[:IMU_DIM] - truth[:IMU_DIM], 4 * (once[:IMU_DIM] - truth[:IMU_DIM]), atol=2e-5)
    assert np.abs(once[:IMU_DIM] - truth[:IMU_DIM]).min() > 0
    np.testing.assert_array_equal(four[IMU_DIM:], once[IMU_DIM:])


def test_an_observation_delay_shows_the_policy_what_it_read_that_many_steps_ago():
    base = _observations(_env(), 8)
    for delay in (1, 3):
        late = _observations(_env(observation_delay=delay), 8)
        for t in range(len(base)):
            np.testing.assert_array_equal(late[t], base[max(0, t - delay)])


def test_stuck_readings_hold_the_last_good_sensor_values_for_their_length():
    base = _observations(_env(), 60)
    stuck = _observations(_env(dropout_probability=0.2, dropout_steps=3), 60)
    phases = slice(IMU_DIM, IMU_DIM + NUM_LEGS)
    good, run, runs = 0, 0, []
    for t in range(1, len(base)):
        np.testing.assert_array_equal(stuck[t][phases], base[t][phases])  # the gait's own clock never sticks
        if np.array_equal(stuck[t], base[t]):
            good, run = t, 0
            continue
        run += 1
        runs.append(run)
        sensors = np.r_[0:IMU_DIM, IMU_DIM + NUM_LEGS : len(base[t])]
        np.testing.assert_array_equal(stuck[t][sensors], base[good][sensors])
    assert runs and max(runs) <= 3


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_rougher_ground_scales_every_height_and_the_centre_of_mass_moves_by_its_shift(engine):
    _needs(engine)
    plain, rough = _env(engine, "rough"), _env(engine, "rough", rough_amplitude_scale=2.5)
    for env in (plain, rough):
        env.reset(seed=SEED)
    np.testing.assert_allclose(rough.world.terrain.heights, 2.5 * plain.world.terrain.heights, rtol=1e-12)
    plain.close(), rough.close()

    def centre(shift: float) -> np.ndarray:
        env = SpotMicroEnv(
            config=scenario(engine=engine, randomize=False, perturbations=PerturbationConfig(com_shift=shift))
        )
        env.reset(seed=SEED)
        world = env.world
        if engine == "mujoco":
            import mujoco

            mujoco.mj_forward(world.model, world.data)
            bodies = list(world._body.values())
            mass = world.model.body_mass[bodies]
            c = (mass[:, None] * world.data.xipos[bodies]).sum(0) / mass.sum()
            origin, rotation = world.data.xpos[world.robot], world.data.xmat[world.robot].reshape(3, 3)
        else:
            cl, robot = world.client, world.robot
            position, orientation = pb.getBasePositionAndOrientation(robot, physicsClientId=cl)
            rotation = np.array(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3)
            info = {link: pb.getDynamicsInfo(robot, link, physicsClientId=cl) for link in world.links}
            links = pb.getLinkStates(robot, world.links[1:], physicsClientId=cl)
            points = [np.array(position)] + [np.array(s[0]) for s in links]
            mass = np.array([info[link][0] for link in world.links])
            c = (mass[:, None] * np.array(points)).sum(0) / mass.sum()
            origin = np.array(position) - rotation @ np.array(info[-1][3])  # the body's frame, not its mass centre
        env.close()
        return rotation.T @ (c - origin)

    np.testing.assert_allclose(centre(0.02) - centre(0.0), [0.02, 0.0, 0.0], atol=1e-6)
