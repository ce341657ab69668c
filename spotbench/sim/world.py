"""One PyBullet world: its own client, the ground, the SpotMicro and its servos.

Many worlds coexist in one process (each has its own physics client), which is what vectorised
environments need. The world steps physics with the servo model in the loop: every physics step
it reads the joints, computes servo torques and applies them (TORQUE_CONTROL), so the robot lags
and saturates as a servo-driven robot does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb
from pybullet_utils import bullet_client

from spotbench.robot import spec
from spotbench.robot.urdf import URDF_PATH
from spotbench.sim.quiet import silent_stdout
from spotbench.sim.randomization import PhysicsDraw
from spotbench.sim.servo import ServoBank
from spotbench.sim.terrain import Terrain, TerrainConfig


@dataclass(frozen=True)
class PhysicsConfig:
    """Physics integration. 1 kHz: the servo's back-EMF damping on the light lower leg
    (tau_s/w0 over ~4.5e-4 kg·m^2) needs dt well under 3 ms to integrate explicitly; the
    convergence test compares the gait at this step and at a quarter of it."""

    dt: float = 0.001
    solver_iterations: int = 20

    def __post_init__(self) -> None:
        if not (0.0 < self.dt <= 0.01) or self.solver_iterations < 1:
            raise ValueError(f"physics dt must be in (0, 0.01] s and solver iterations >= 1, got {self}")


class World:
    """The simulated robot on its ground, in its own PyBullet client."""

    def __init__(self, terrain: TerrainConfig, physics: PhysicsConfig, gui: bool = False) -> None:
        with silent_stdout():
            self.bullet = bullet_client.BulletClient(pb.GUI if gui else pb.DIRECT)
        self.client = self.bullet._client
        self.physics = physics
        c = self.client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(physics.dt, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=physics.solver_iterations, physicsClientId=c)
        self.terrain = Terrain(c, terrain)
        # URDF_USE_INERTIA_FROM_FILE: keep the inertias computed from the shapes in spec;
        # no URDF_USE_SELF_COLLISION: self-collision costs ~13x and the legs cannot reach each other.
        self.robot = pb.loadURDF(str(URDF_PATH), [0, 0, 0.3], flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        names = {pb.getJointInfo(self.robot, j, physicsClientId=c)[1].decode(): j for j in range(pb.getNumJoints(self.robot, physicsClientId=c))}
        self.joint_ids = [names[f"{leg}_{kind}"] for leg in spec.LEG_NAMES for kind in spec.JOINT_KINDS]
        self.foot_links = [names[f"{leg}_foot_fixed"] for leg in spec.LEG_NAMES]
        self.links = [-1] + sorted(names.values())
        self.nominal_masses = {link: pb.getDynamicsInfo(self.robot, link, physicsClientId=c)[0] for link in self.links}
        self.nominal_inertia = {link: pb.getDynamicsInfo(self.robot, link, physicsClientId=c)[2] for link in self.links}
        # Disable PyBullet's default velocity motors: the servo model alone drives the joints.
        pb.setJointMotorControlArray(self.robot, self.joint_ids, pb.VELOCITY_CONTROL, forces=[0.0] * spec.NUM_JOINTS, physicsClientId=c)
        for link in self.links:
            pb.changeDynamics(self.robot, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self.servos = ServoBank(spec.SERVO, spec.JOINT_LIMITS_LOWER, spec.JOINT_LIMITS_UPPER, physics.dt)
        self.set_supply(spec.NOMINAL_BATTERY_VOLTAGE, 0.0)
        self._torque_mode = pb.TORQUE_CONTROL
        self.torque_log: list[list[float]] | None = None

    @property
    def last_torque(self) -> np.ndarray:
        """Total servo torques (12) at the last servo-chip update."""
        return np.array(self.servos.torque)

    # --- state ------------------------------------------------------------------------------
    def apply_physics(self, draw: PhysicsDraw) -> None:
        """Write an episode's physical parameters into PyBullet and the servos."""
        c = self.client
        for link, mass in draw.link_masses.items():
            scale = draw.inertia_scale.get(link, 1.0)
            inertia = [v * scale for v in self.nominal_inertia[link]]
            pb.changeDynamics(self.robot, link, mass=mass, localInertiaDiagonal=inertia, physicsClientId=c)
        for link, mu in draw.foot_friction.items():
            pb.changeDynamics(self.robot, link, lateralFriction=mu, physicsClientId=c)
        self.set_supply(draw.battery_voltage, draw.motor_damping)

    def set_supply(self, voltage: float, damping: float) -> None:
        """Battery voltage and viscous damping into the servo model and PyBullet's joint damping."""
        self.servos.set_supply(voltage, damping)
        for joint in self.joint_ids:
            pb.changeDynamics(self.robot, joint, jointDamping=self.servos.joint_damping, physicsClientId=self.client)

    def reset_robot(self, position: np.ndarray, orientation: np.ndarray, joint_angles: np.ndarray) -> None:
        """Teleport the robot, at rest, with the servos holding `joint_angles`."""
        c = self.client
        pb.resetBasePositionAndOrientation(self.robot, list(position), list(orientation), physicsClientId=c)
        pb.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for joint, angle in zip(self.joint_ids, joint_angles):
            pb.resetJointState(self.robot, joint, float(angle), 0.0, physicsClientId=c)
        self.servos.reset(joint_angles)
        # Contact points are those of the last collision pass: refresh them for the new pose, or
        # the first observation of an episode would report the previous episode's contacts.
        pb.performCollisionDetection(physicsClientId=c)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and speeds (12 each, leg-major)."""
        states = pb.getJointStates(self.robot, self.joint_ids, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def base_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Base position, orientation quaternion (x y z w), linear and angular velocity (world)."""
        c = self.client
        pos, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
        lin, ang = pb.getBaseVelocity(self.robot, physicsClientId=c)
        return np.array(pos), np.array(orn), np.array(lin), np.array(ang)

    def rotation(self, orientation: np.ndarray) -> np.ndarray:
        """Body-to-world rotation matrix of a quaternion."""
        return np.array(pb.getMatrixFromQuaternion(list(orientation), physicsClientId=self.client)).reshape(3, 3)

    def ground_contacts(self) -> tuple[np.ndarray, bool]:
        """Which feet touch the ground (4 bools), and whether any non-foot link does (a fall)."""
        points = pb.getContactPoints(bodyA=self.robot, bodyB=self.terrain.body, physicsClientId=self.client)
        feet = np.zeros(len(self.foot_links), dtype=bool)
        body_hit = False
        foot_index = {link: i for i, link in enumerate(self.foot_links)}
        for point in points:
            i = foot_index.get(point[3])
            if i is None:
                body_hit = body_hit or point[3] == -1
            else:
                feet[i] = True
        return feet, body_hit

    def foot_velocities(self) -> np.ndarray:
        """World linear velocities (4, 3) of the foot centres."""
        states = pb.getLinkStates(self.robot, self.foot_links, computeLinkVelocity=1, physicsClientId=self.client)
        return np.array([s[6] for s in states])

    def foot_positions(self) -> np.ndarray:
        """World positions (4, 3) of the foot centres."""
        states = pb.getLinkStates(self.robot, self.foot_links, physicsClientId=self.client)
        return np.array([s[4] for s in states])

    # --- stepping ---------------------------------------------------------------------------
    def step(self, substeps: int) -> float:
        """Advance `substeps` physics steps with the servos in the loop: at each servo-chip update
        the joints are read and new duty torques computed; every physics step the duty torques are
        applied (PyBullet clears applied torques after each step) and PyBullet adds the joint
        damping. Returns the mechanical energy the servos delivered, sum |tau * qd| * dt (J),
        evaluated at the chip updates. While `torque_log` is a list, each physics step's applied
        torques are appended to it (to replay the physics alone, see spotbench.envs.benchmark)."""
        c, robot, joints, mode = self.client, self.robot, self.joint_ids, self._torque_mode
        servos, record = self.servos, self.torque_log
        get_states, set_motors, step = pb.getJointStates, pb.setJointMotorControlArray, pb.stepSimulation
        hold = servos.update_steps * self.physics.dt
        energy = 0.0
        drive = servos.drive
        for _ in range(substeps):
            if servos.due():
                drive = servos.update_from_states(get_states(robot, joints, physicsClientId=c))
                energy += servos.power * hold
            if record is not None:
                record.append(drive)
            set_motors(robot, joints, mode, forces=drive, physicsClientId=c)
            step(physicsClientId=c)
            servos.tick()
        return energy

    def close(self) -> None:
        """Disconnect through the BulletClient, which marks itself closed: a bare disconnect would
        let its destructor later disconnect whichever new world reused the client id."""
        if self.bullet._client >= 0:
            try:
                self.bullet.disconnect()
            except pb.error:
                pass
