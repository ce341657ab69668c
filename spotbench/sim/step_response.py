"""A servo's step response with the base held in the air: how the engines are checked against each
other and against the datasheet (rise time and overshoot of one joint after a step of its target).

One measurement, used by tests/test_mujoco.py and benchmarks/engines_agree.py, so that the test
and the numbers in docs/simulator.md cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spotbench.robot import kinematics
from spotbench.sim.config import PhysicsConfig, TerrainConfig, check_engine
from spotbench.sim.engine import SimWorld

HOLD_HEIGHT = 0.6
"""Base height (m) at which the robot is held: its feet a leg's length clear of the floor."""
SETTLE_STEPS = 300
"""Physics steps at the stand pose before the step (the servos settle from the reset)."""
RECORD_STEPS = 250
"""Physics steps recorded after the step: 0.25 s at 1 kHz, well past the slowest joint's rise."""


@dataclass(frozen=True)
class StepResponse:
    rise_s: float
    """10 to 90 % rise time (s)."""
    overshoot: float
    """Peak beyond the target as a fraction of the step (0 for none)."""


def held_world(engine: str, armature_on_links: bool = False) -> SimWorld:
    """A world of `engine` on flat ground with the robot's base fixed HOLD_HEIGHT above it. With
    `armature_on_links` (MuJoCo only), the rotor inertia sits on the child links as PyBullet,
    which has no joint armature, must carry it."""
    check_engine(engine)
    terrain, physics = TerrainConfig(), PhysicsConfig()
    if engine == "mujoco":
        from spotbench.sim.mujoco_world import MujocoWorld

        world = MujocoWorld(terrain, physics, fixed_base=HOLD_HEIGHT)
        if armature_on_links:
            world.armature_on_links()
        return world
    if armature_on_links:
        raise ValueError("armature_on_links is MuJoCo's option: PyBullet always carries the armature on the links")
    from spotbench.sim.bullet import pb
    from spotbench.sim.world import World

    bullet = World(terrain, physics)
    bullet.reset_robot(np.array([0, 0, HOLD_HEIGHT]), np.array([0, 0, 0, 1.0]), kinematics.stand_angles())
    held = [0.0, 0.0, HOLD_HEIGHT]
    pb.createConstraint(
        bullet.robot, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], held, physicsClientId=bullet.client
    )
    return bullet


def step_response(world: SimWorld, joint: int, step: float) -> StepResponse:
    """Rise time and overshoot of `joint` (0..11, spec's order) after its target jumps by `step`
    (rad) from the stand pose, in a world from `held_world`."""
    stand = kinematics.stand_angles()
    world.reset_robot(np.array([0, 0, HOLD_HEIGHT]), np.array([0, 0, 0, 1.0]), stand)
    world.step(SETTLE_STEPS)
    target = stand.copy()
    target[joint] += step
    world.command(target)
    start = world.state().joint_angles[joint]
    angles = []
    for _ in range(RECORD_STEPS):
        world.step(1)
        angles.append(world.state().joint_angles[joint])
    response = (np.array(angles) - start) / step
    steps_to_90 = int(np.argmax(response >= 0.9)) - int(np.argmax(response >= 0.1))
    return StepResponse(rise_s=steps_to_90 * world.physics.dt, overshoot=float(response.max() - 1.0))
