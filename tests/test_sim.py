"""Simulation core against the paper: URDF in PyBullet, servo lag and saturation, domain
randomisation that lands in the physics, standing, IMU, terrain."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.robot import kinematics, spec
from spotbench.sim.config import PhysicsConfig, TerrainConfig
from spotbench.sim.randomization import RandomizationConfig
from spotbench.sim.sensors import Imu, NoiseConfig, roll_pitch
from spotbench.sim.world import World, contact_slip_speed

HIP = 1  # FL hip pitch, index in the 12 joints
KNEE = 2


def test_urdf_loads_with_spec_masses_and_inertias(world_factory):
    world = world_factory()
    c, robot = world.client, world.robot
    assert len(world.joint_ids) == spec.NUM_JOINTS and len(world.foot_links) == 4
    base = pb.getDynamicsInfo(robot, -1, physicsClientId=c)
    assert base[0] == pytest.approx(spec.BODY_MASS)
    np.testing.assert_allclose(base[2], spec.box_inertia(spec.BODY_MASS, spec.BODY_SIZE), rtol=1e-5)
    lower = pb.getDynamicsInfo(robot, world.joint_ids[2], physicsClientId=c)
    assert lower[0] == pytest.approx(spec.LOWER_LEG_MASS)
    # The knee servo's armature sits on the lower leg, about the knee axis (y) and the leg's z.
    expected = np.array(spec.box_inertia(spec.LOWER_LEG_MASS, spec.LOWER_LEG_SIZE)) + [0.0, 1.0, 1.0] * np.array(
        spec.SERVO.armature
    )
    np.testing.assert_allclose(lower[2], expected, rtol=1e-5)
    total = sum(pb.getDynamicsInfo(robot, link, physicsClientId=c)[0] for link in world.links)
    assert total == pytest.approx(spec.TOTAL_MASS)
    for joint, lo, hi in zip(world.joint_ids, spec.JOINT_LIMITS_LOWER, spec.JOINT_LIMITS_UPPER):
        info = pb.getJointInfo(robot, joint, physicsClientId=c)
        assert (info[8], info[9]) == pytest.approx((lo, hi))


def _step_response(world, voltage: float, damping: float, step: float = 0.5, seconds: float = 0.25, joint: int = HIP):
    """Pin the base in the air, hold the stand pose, then command a step on one joint (the FL
    hip by default). Returns per-physics-step angle, speed and torque after the command."""
    c = world.client
    stand = kinematics.stand_angles()
    world.reset_robot(np.array([0, 0, 0.6]), np.array([0, 0, 0, 1.0]), stand)
    pb.createConstraint(world.robot, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], [0, 0, 0.6], physicsClientId=c)
    world.set_supply(voltage, damping)
    world.step(300)
    target = stand.copy()
    target[joint] += step
    world.servos.command(target)
    start = world.state().joint_angles[joint]
    angles, speeds, torques = [], [], []
    for _ in range(int(seconds / world.physics.dt)):
        world.step(1)
        state = world.state()
        angles.append(state.joint_angles[joint])
        speeds.append(state.joint_speeds[joint])
        torques.append(world.last_torque.copy())
    return np.array(angles), np.array(speeds), np.array(torques), start


def _time_to(angles: np.ndarray, start: float, fraction: float, step: float = 0.5) -> int:
    return int(np.argmax(angles - start >= fraction * step))


def test_servo_lags_by_its_delay_then_moves_no_faster_than_no_load_speed(world_factory):
    world = world_factory()
    angles, speeds, torques, start = _step_response(world, 7.4, 0.0)
    delay = world.servos.delay_steps
    assert delay == round(spec.SERVO.delay / world.physics.dt) > 0
    assert np.all(np.abs(angles[: delay - 1] - start) < 2e-3), "the servo moved before its transport delay"
    assert abs(angles[delay + 15] - start) > 0.02, "the servo did not move after its delay"
    limit = spec.SERVO.no_load_speed_at(7.4)
    assert np.max(np.abs(speeds)) <= limit * 1.01
    assert np.max(np.abs(speeds)) > 0.6 * limit, "a 0.5 rad step should drive the servo near its top speed"
    stall = spec.SERVO.stall_torque_at(7.4)
    assert np.max(np.abs(torques)) <= stall + 1e-9
    assert np.max(np.abs(torques[:, HIP])) == pytest.approx(stall), "a large step saturates the servo"
    assert abs(angles[-1] - (kinematics.stand_angles()[HIP] + 0.5)) < 0.03, "the servo settles on its target"


def test_servo_has_a_geared_motors_mechanical_time_constant(world_factory):
    """With the armature, a large step on the light knee takes milliseconds to reach speed (a
    motor's tau_m), not the single millisecond a bare link needs, and still tops out under the
    no-load speed."""
    world = world_factory()
    _, speeds, _, _ = _step_response(world, 7.4, 0.0, step=-0.8, joint=KNEE)
    speeds = np.abs(speeds[world.servos.delay_steps :])
    peak = speeds.max()
    assert 0.7 * spec.SERVO.no_load_speed_at(7.4) < peak <= 1.01 * spec.SERVO.no_load_speed_at(7.4)
    rise = int(np.argmax(speeds >= 0.63 * peak)) * world.physics.dt
    assert 0.5 * spec.SERVO.mechanical_time_constant < rise < 4 * spec.SERVO.mechanical_time_constant, rise


def _damping_margin(mass_scale: float, voltage: float, configs: np.ndarray) -> float:
    """max dt * lambda(M^-1 D) over joint configurations, from PyBullet's own mass matrix of a
    fresh world (PyBullet caches the tree calculateMassMatrix uses, so one world per draw)."""
    world = World(TerrainConfig(), PhysicsConfig())
    try:
        c = world.client
        for link in world.links:
            pb.changeDynamics(world.robot, link, mass=world.nominal_masses[link] * mass_scale, physicsClientId=c)
        world._set_inertias({link: mass_scale for link in world.links})
        world.set_supply(voltage, RandomizationConfig().motor_damping[1])
        d = np.zeros(6 + spec.NUM_JOINTS)
        d[6:] = world.servos.joint_damping
        worst = 0.0
        for q in configs:
            mass = np.array(pb.calculateMassMatrix(world.robot, q.tolist(), physicsClientId=c))
            worst = max(worst, float(np.linalg.eigvals(np.linalg.solve(mass, np.diag(d))).real.max()))
        return worst * world.physics.dt
    finally:
        world.close()


def test_explicit_joint_damping_is_stable_over_the_joint_box_and_every_draw(rng):
    """PyBullet integrates joint damping explicitly: stable while dt*lambda_max(M^-1 D) < 2. With
    the armature it stays under 1 over random configurations of the whole joint-limit box, the
    straight-knee corners included, at the lightest and heaviest mass draws and both voltage ends."""
    configs = rng.uniform(spec.JOINT_LIMITS_LOWER, spec.JOINT_LIMITS_UPPER, size=(150, spec.NUM_JOINTS))
    configs[:10, 2::3] = spec.JOINT_UPPER[2]  # straight knees, the stiffest case without armature
    for scale in RandomizationConfig().mass_scale:
        for voltage in RandomizationConfig().battery_voltage:
            assert _damping_margin(scale, voltage, configs) < 1.0


def test_contact_point_of_a_rolling_sphere_does_not_slip():
    """Slip is the contact point's tangential speed: a foot-sized sphere rolling at 0.3 m/s shows
    none, one sliding without rotation shows its full speed."""
    c = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c), physicsClientId=c)
        r = spec.FOOT_RADIUS
        ball = pb.createMultiBody(
            0.01,
            pb.createCollisionShape(pb.GEOM_SPHERE, radius=r, physicsClientId=c),
            basePosition=[0, 0, r],
            physicsClientId=c,
        )
        for spin, expected in ((0.3 / r, 0.0), (0.0, 0.3)):
            pb.resetBasePositionAndOrientation(ball, [0, 0, r - 1e-4], [0, 0, 0, 1], physicsClientId=c)
            pb.resetBaseVelocity(ball, [0.3, 0, 0], [0, spin, 0], physicsClientId=c)
            pb.performCollisionDetection(physicsClientId=c)
            point = pb.getContactPoints(bodyA=ball, physicsClientId=c)[0]
            centre, _ = pb.getBasePositionAndOrientation(ball, physicsClientId=c)
            v, w = pb.getBaseVelocity(ball, physicsClientId=c)
            assert contact_slip_speed(centre, v, w, point[5], point[7]) == pytest.approx(expected, abs=1e-3)
    finally:
        pb.disconnect(c)


@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_episode_depends_only_on_its_seed(terrain):
    """The same seed and actions give the same episode bit for bit, in a fresh env and in one
    that first ran an unrelated episode to a fall."""
    used, fresh = SpotMicroEnv(terrain=terrain), SpotMicroEnv(terrain=terrain)
    try:
        used.reset(seed=5, options={"orientation": [0.5, 0.0, 0.0, 0.866], "position": [0.0, 0.0, 0.25]})
        noise = np.random.default_rng(0)
        for _ in range(100):
            _, _, terminated, truncated, info = used.step(np.clip(noise.normal(0, 0.8, 14), -1, 1))
            if terminated or truncated:
                break
        assert terminated and info["fell"], "the unrelated episode should end in a fall"
        a, _ = used.reset(seed=77)
        b, _ = fresh.reset(seed=77)
        assert np.array_equal(a, b)
        for _ in range(150):
            a, ra, *_ = used.step(np.zeros(14))
            b, rb, *_ = fresh.step(np.zeros(14))
            assert np.array_equal(a, b) and ra == rb
        assert np.array_equal(used.world.state().position, fresh.world.state().position)
    finally:
        used.close()
        fresh.close()


def test_low_battery_is_slower_and_damping_slows_further(world_factory):
    full, _, _, start = _step_response(world_factory(), 8.4, 0.0)
    empty, empty_speed, _, _ = _step_response(world_factory(), 7.0, 0.0)
    damped, damped_speed, _, _ = _step_response(world_factory(), 7.0, 0.01)
    assert _time_to(empty, start, 0.9) > _time_to(full, start, 0.9) + 3
    assert np.max(damped_speed) < np.max(empty_speed) * 0.99
    assert _time_to(damped, start, 0.9) >= _time_to(empty, start, 0.9)


def test_randomization_lands_in_pybullet_and_follows_the_seed():
    env = SpotMicroEnv(randomize=True)
    other = SpotMicroEnv(randomize=True)
    try:
        c, robot = env.world.client, env.world.robot
        draws = []
        for episode in range(4):
            env.reset(seed=100 + episode)
            draw = env.physics_params()
            draws.append(draw)
            ranges = env.config.randomization
            assert ranges.battery_voltage[0] <= draw["battery_voltage"] <= ranges.battery_voltage[1]
            assert ranges.motor_damping[0] <= draw["motor_damping"] <= ranges.motor_damping[1]
            assert set(draw["link_masses"]) == set(env.world.links) and -1 in draw["link_masses"]
            for link, mass in draw["link_masses"].items():
                nominal = env.world.nominal_masses[link]
                assert 0.8 * nominal - 1e-12 <= mass <= 1.2 * nominal + 1e-12
                assert pb.getDynamicsInfo(robot, link, physicsClientId=c)[0] == pytest.approx(mass)
            assert set(draw["foot_friction"]) == set(env.world.foot_links)
            for link, mu in draw["foot_friction"].items():
                assert 0.8 <= mu <= 1.5
                assert pb.getDynamicsInfo(robot, link, physicsClientId=c)[1] == pytest.approx(mu)
            assert env.world.servos.voltage == draw["battery_voltage"]
            assert env.world.servos.damping == draw["motor_damping"]
            assert env.world.servos.joint_damping == pytest.approx(
                env.world.servos.back_emf_damping + draw["motor_damping"]
            )
            assert env.world.servos.stall_torque == pytest.approx(spec.SERVO.stall_torque_at(draw["battery_voltage"]))
        assert len({d["battery_voltage"] for d in draws}) == 4
        assert len({d["foot_friction"][env.world.foot_links[0]] for d in draws}) == 4
        assert len({d["link_masses"][-1] for d in draws}) == 4
        other.reset(seed=101)
        assert other.physics_params() == draws[1]
    finally:
        env.close()
        other.close()


def test_nominal_environment_does_not_randomize():
    env = SpotMicroEnv(randomize=False)
    try:
        env.reset(seed=1)
        first = env.physics_params()
        env.reset(seed=2)
        assert env.physics_params() == first
        assert first["motor_damping"] == 0.0 and first["link_masses"][-1] == pytest.approx(spec.BODY_MASS)
    finally:
        env.close()


def test_friction_draw_changes_how_far_a_pushed_robot_slides():
    """Friction is not just stored: a sideways push at foot height (no tipping moment) of 0.9x the
    robot's weight slides its feet several times further on friction 0.8 than on 1.5 (PyBullet's
    contact is not an ideal Coulomb cone: feet creep a little below the limit)."""
    slides = []
    for mu in (0.8, 1.5):
        env = SpotMicroEnv(randomize=False)
        try:
            env.reset(seed=0)
            w = env.world
            for link in w.foot_links:
                pb.changeDynamics(w.robot, link, lateralFriction=mu, physicsClientId=w.client)
            w.servos.command(kinematics.stand_angles())
            w.step(500)
            start = w.state().position
            feet = w.foot_positions()
            push = [0.0, 0.9 * spec.TOTAL_MASS * 9.81, 0.0]
            for _ in range(300):
                point = [start[0], w.state().position[1], spec.FOOT_RADIUS]
                pb.applyExternalForce(w.robot, -1, push, point, pb.WORLD_FRAME, physicsClientId=w.client)
                w.step(1)
            slides.append(float(np.mean(w.foot_positions()[:, 1] - feet[:, 1])))
        finally:
            env.close()
    assert slides[0] > 0.05 and slides[0] > 2.5 * slides[1], slides


def test_robot_stands_for_five_seconds_with_randomization():
    env = SpotMicroEnv(randomize=True)
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            w = env.world
            w.servos.command(kinematics.stand_angles())
            heights = []
            for _ in range(250):  # 5 s of 20 ms control steps
                w.step(env.config.substeps)
                heights.append(w.state().position[2])
            state = w.state()
            roll, pitch = roll_pitch(state.rotation)
            heights = np.array(heights[25:])
            assert heights.min() > 0.15 and np.ptp(heights) < 0.01
            assert abs(roll) < 0.05 and abs(pitch) < 0.05
            assert state.foot_contact.all() and not state.body_contact
            assert state.foot_slip.max() < 1e-3, "a standing robot's feet do not slide"
    finally:
        env.close()


def test_imu_at_rest_reads_gravity_up_and_no_rotation(world_factory, rng):
    world = world_factory()
    stand = kinematics.stand_angles()
    world.reset_robot(np.array([0, 0, 0.185]), np.array([0, 0, 0, 1.0]), stand)
    world.step(1000)
    imu = Imu(NoiseConfig())
    imu.reset(rng)
    v0 = world.state().linear_velocity
    world.step(20)
    state = world.state()
    reading = imu.read(state.rotation, state.angular_velocity, (state.linear_velocity - v0) / 0.02, rng)
    assert reading[7] == pytest.approx(9.81, abs=0.5)
    np.testing.assert_allclose(reading[5:7], 0.0, atol=0.5)
    np.testing.assert_allclose(reading[2:5], 0.0, atol=0.1)
    np.testing.assert_allclose(reading[0:2], 0.0, atol=0.05)


def test_rough_terrain_heights_match_pybullet_and_change_every_reset(world_factory, rng):
    world = world_factory("rough")
    terrain = world.terrain
    terrain.regenerate(rng)
    first = terrain.heights.copy()
    cfg = terrain.config
    for i, j in [(40, 20), (41, 25), (60, 10), (100, 30)]:
        x = terrain.START_X + i * cfg.cell_size
        y = (j - 0.5 * (terrain.heights.shape[0] - 1)) * cfg.cell_size
        hit = pb.rayTest([x, y, 1.0], [x, y, -1.0], physicsClientId=world.client)[0]
        assert hit[0] == terrain.body
        assert hit[3][2] == pytest.approx(terrain.heights[j, i], abs=1e-4)
    terrain.regenerate(rng)
    assert not np.allclose(first, terrain.heights)
    assert 0.0 <= terrain.heights.min() and terrain.heights.max() <= cfg.amplitude


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_rough_resets_do_not_grow_memory():
    env = SpotMicroEnv(terrain="rough")
    try:
        for seed in range(20):
            env.reset(seed=seed)
        before = _rss_mb()
        for seed in range(300):
            env.reset(seed=seed)
        assert _rss_mb() - before < 20.0
    finally:
        env.close()


def test_bad_terrain_config_is_rejected():
    with pytest.raises(ValueError, match="terrain"):
        TerrainConfig(kind="lava")
