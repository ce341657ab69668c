"""One PyBullet world: its own client, the ground, the SpotMicro and its servos.

Many worlds coexist in one process (each has its own physics client), which is what vectorised
environments need. The world steps physics with the servo model in the loop: at every servo-chip
update it reads the joints and computes servo torques, applied every physics step
(TORQUE_CONTROL), so the robot lags and saturates as a servo-driven robot does. Once per control
step it reads everything the environment needs in one `RobotState`.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from spotbench.robot import spec
from spotbench.robot.urdf import URDF_PATH, urdf_text
from spotbench.sim.bullet import bullet_client, pb
from spotbench.sim.config import PhysicsConfig, TerrainConfig
from spotbench.sim.perturbations import PerturbationConfig, base_com_offset
from spotbench.sim.quiet import silenced
from spotbench.sim.randomization import PhysicsDraw
from spotbench.sim.servo import ServoBank
from spotbench.sim.state import RobotState, contact_slip_speed
from spotbench.sim.terrain import Terrain

_PARKING = [0.0, 0.0, 1.0e3]
"""Far above any ground: where a reset moves the robot first, so that PyBullet drops its contact
manifolds (and their warm-start impulses) before the robot is placed for the new episode."""


def _load_robot(client: int, perturbations: PerturbationConfig) -> int:
    """The robot from the packaged URDF; with a centre-of-mass shift, from the same URDF with the
    body's mass centre moved (PyBullet cannot move a loaded link's mass centre), read from a
    temporary file."""
    flags = pb.URDF_USE_INERTIA_FROM_FILE
    if perturbations.com_shift == 0.0:
        return pb.loadURDF(str(URDF_PATH), [0, 0, 0.3], flags=flags, physicsClientId=client)
    centre = tuple(float(v) for v in base_com_offset(perturbations))
    with tempfile.TemporaryDirectory(prefix="spotbench-urdf-") as folder:
        path = Path(folder) / URDF_PATH.name
        path.write_text(urdf_text((centre[0], centre[1], centre[2])), encoding="utf-8")
        return pb.loadURDF(str(path), [0, 0, 0.3], flags=flags, physicsClientId=client)


class World:
    """The simulated robot on its ground, in its own PyBullet client."""

    engine = "pybullet"

    def __init__(
        self,
        terrain: TerrainConfig,
        physics: PhysicsConfig,
        gui: bool = False,
        perturbations: PerturbationConfig | None = None,
    ) -> None:
        perturbations = perturbations or PerturbationConfig()
        with silenced():
            self.bullet = bullet_client.BulletClient(pb.GUI if gui else pb.DIRECT)
        self.client = self.bullet._client
        self.physics = physics
        c = self.client
        pb.setGravity(0, 0, -spec.GRAVITY, physicsClientId=c)
        pb.setTimeStep(physics.dt, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            numSolverIterations=physics.solver_iterations, deterministicOverlappingPairs=1, physicsClientId=c
        )
        self.terrain = Terrain(c, terrain)
        # URDF_USE_INERTIA_FROM_FILE: keep the inertias computed from the shapes in spec;
        # no URDF_USE_SELF_COLLISION: self-collision costs ~13x and the legs cannot reach each other.
        self.robot = _load_robot(c, perturbations)
        count = pb.getNumJoints(self.robot, physicsClientId=c)
        names = {pb.getJointInfo(self.robot, j, physicsClientId=c)[1].decode(): j for j in range(count)}
        self.joint_ids = [names[f"{leg}_{kind}"] for leg in spec.LEG_NAMES for kind in spec.JOINT_KINDS]
        self.foot_links = [names[f"{leg}_foot_fixed"] for leg in spec.LEG_NAMES]
        self.links = [-1] + sorted(names.values())
        self.nominal_masses = {link: pb.getDynamicsInfo(self.robot, link, physicsClientId=c)[0] for link in self.links}
        self.nominal_inertia = {link: pb.getDynamicsInfo(self.robot, link, physicsClientId=c)[2] for link in self.links}
        self._armature_axis = {
            joint: spec.JOINT_AXES[i % spec.JOINTS_PER_LEG] for i, joint in enumerate(self.joint_ids)
        }
        """Joint (= child link) index -> axis index of the servo's armature on that link."""
        # Disable PyBullet's default velocity motors: the servo model alone drives the joints.
        pb.setJointMotorControlArray(
            self.robot, self.joint_ids, pb.VELOCITY_CONTROL, forces=[0.0] * spec.NUM_JOINTS, physicsClientId=c
        )
        for link in self.links:
            pb.changeDynamics(self.robot, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self.servos = ServoBank(
            spec.SERVO, spec.JOINT_LIMITS_LOWER, spec.JOINT_LIMITS_UPPER, physics.dt, perturbations.torque_scale
        )
        self._push: list[float] | None = None
        """A push's force (N, world frame) for the next physics step (SimWorld.push)."""
        self._set_inertias({})
        self.set_supply(spec.NOMINAL_BATTERY_VOLTAGE, 0.0)
        self._foot_index = {link: i for i, link in enumerate(self.foot_links)}
        self.physics_time = 0.0
        """Wall-clock seconds spent inside PyBullet's stepSimulation: the honest denominator of
        the environment's overhead (spotbench.envs.benchmark)."""
        self.chip_time = 0.0
        """Wall-clock seconds of the step loop outside stepSimulation: the servo chip's updates
        (getJointStates and the chip's loop) and handing its drive to PyBullet (one
        setJointMotorControlArray per physics step)."""

    @property
    def last_torque(self) -> np.ndarray:
        """Total servo torques (12) at the last servo-chip update."""
        return np.array(self.servos.torque)

    # --- physical parameters ----------------------------------------------------------------
    def apply_physics(self, draw: PhysicsDraw) -> None:
        """Write an episode's physical parameters into PyBullet and the servos."""
        c = self.client
        for link, mass in draw.link_masses.items():
            pb.changeDynamics(self.robot, link, mass=mass, physicsClientId=c)
        self._set_inertias(draw.inertia_scale)
        for link, mu in draw.foot_friction.items():
            pb.changeDynamics(self.robot, link, lateralFriction=mu, physicsClientId=c)
        self.set_supply(draw.battery_voltage, draw.motor_damping)

    def _set_inertias(self, scale: dict[int, float]) -> None:
        """Link inertias, scaled with their masses, plus each servo's armature on its joint's
        child link: J about the joint axis and J about the link's z axis (a physical inertia
        needs its two smaller moments to sum to at least the largest, and z is the leg's long
        axis). PyBullet has no joint armature. Carried by the child link, the rotor's inertia
        also turns with the body, which a real rotor behind a ~200:1 gear does not: the
        whole-robot inertia grows (docs/simulator.md gives the numbers)."""
        armature = spec.SERVO.armature
        for link in self.links:
            inertia = [v * scale.get(link, 1.0) for v in self.nominal_inertia[link]]
            axis = self._armature_axis.get(link)
            if axis is not None:
                inertia[axis] += armature
                inertia[2] += armature
            pb.changeDynamics(self.robot, link, localInertiaDiagonal=inertia, physicsClientId=self.client)

    def set_supply(self, voltage: float, damping: float) -> None:
        """Battery voltage and viscous damping into the servo model and PyBullet's joint damping."""
        self.servos.set_supply(voltage, damping)
        for joint in self.joint_ids:
            pb.changeDynamics(self.robot, joint, jointDamping=self.servos.joint_damping, physicsClientId=self.client)

    # --- state ------------------------------------------------------------------------------
    def reset_robot(self, position: np.ndarray, orientation: np.ndarray, joint_angles: np.ndarray) -> None:
        """Teleport the robot, at rest, with the servos holding `joint_angles`. The episode that
        follows depends on nothing that ran before: the robot is first lifted clear of the ground
        so that PyBullet discards its contact manifolds, whose cached impulses warm-start the
        solver (on a height field they otherwise carry one episode into the next)."""
        c = self.client
        pb.resetBasePositionAndOrientation(self.robot, _PARKING, [0, 0, 0, 1], physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)
        pb.resetBasePositionAndOrientation(self.robot, list(position), list(orientation), physicsClientId=c)
        pb.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for joint, angle in zip(self.joint_ids, joint_angles):
            pb.resetJointState(self.robot, joint, float(angle), 0.0, physicsClientId=c)
        self.servos.reset(joint_angles)
        # Contact points are those of the last collision pass: refresh them for the new pose, or
        # the first observation of an episode would report no contacts.
        pb.performCollisionDetection(physicsClientId=c)

    def state(self) -> RobotState:
        """One reading of base, joints and ground contacts."""
        c, robot = self.client, self.robot
        pos, orn = pb.getBasePositionAndOrientation(robot, physicsClientId=c)
        lin, ang = pb.getBaseVelocity(robot, physicsClientId=c)
        joints = pb.getJointStates(robot, self.joint_ids, physicsClientId=c)
        contact, slip, body_hit = self._contacts()
        return RobotState(
            position=np.array(pos),
            orientation=np.array(orn),
            rotation=np.array(pb.getMatrixFromQuaternion(orn, physicsClientId=c)).reshape(3, 3),
            linear_velocity=np.array(lin),
            angular_velocity=np.array(ang),
            joint_angles=np.array([s[0] for s in joints]),
            joint_speeds=np.array([s[1] for s in joints]),
            foot_contact=contact,
            foot_slip=slip,
            body_contact=body_hit,
        )

    def _contacts(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """Feet pressing on the ground, their contact points' tangential speeds, and whether any
        non-foot link touches the ground. A foot's contact counts only with positive normal force
        (PyBullet also reports points within its contact margin that carry none); where a foot has
        several points (a height field's triangles), the one carrying the most force is used."""
        c = self.client
        points = pb.getContactPoints(bodyA=self.robot, bodyB=self.terrain.body, physicsClientId=c)
        n_feet = len(self.foot_links)
        contact = np.zeros(n_feet, dtype=bool)
        slip = np.zeros(n_feet)
        body_hit = False
        best: dict[int, tuple] = {}
        for point in points:
            i = self._foot_index.get(point[3])
            if i is None:
                body_hit = body_hit or point[3] == -1
            elif point[9] > 0.0 and (i not in best or point[9] > best[i][9]):
                best[i] = point
        if best:
            states = pb.getLinkStates(self.robot, self.foot_links, computeLinkVelocity=1, physicsClientId=c)
            for i, point in best.items():
                contact[i] = True
                slip[i] = contact_slip_speed(states[i][0], states[i][6], states[i][7], point[5], point[7])
        return contact, slip, body_hit

    def foot_positions(self) -> np.ndarray:
        """World positions (4, 3) of the foot centres."""
        states = pb.getLinkStates(self.robot, self.foot_links, physicsClientId=self.client)
        return np.array([s[4] for s in states])

    # --- stepping ---------------------------------------------------------------------------
    def command(self, joint_targets: np.ndarray) -> None:
        """Send the servos new position targets (12, rad); they act after the servo's delay."""
        self.servos.command(joint_targets)

    def push(self, impulse: np.ndarray) -> None:
        """Push the body with `impulse` (N·s, world frame) at its mass centre: a force of impulse / dt
        during the next physics step."""
        self._push = (np.asarray(impulse, dtype=float) / self.physics.dt).tolist()

    def step(self, substeps: int) -> float:
        """Advance `substeps` physics steps with the servos in the loop: at each servo-chip update
        the joints are read and new duty torques computed; every physics step the duty torques are
        applied (PyBullet clears applied torques after each step) and PyBullet adds the joint
        damping. Returns the mechanical energy the servos delivered, sum |tau * qd| * dt (J),
        evaluated at the chip updates. Time inside stepSimulation accumulates in physics_time, time
        in the chip's updates in chip_time."""
        c, robot, joints, mode = self.client, self.robot, self.joint_ids, pb.TORQUE_CONTROL
        servos = self.servos
        get_states, set_motors, step, clock = (
            pb.getJointStates,
            pb.setJointMotorControlArray,
            pb.stepSimulation,
            time.perf_counter,
        )
        hold = servos.update_steps * self.physics.dt
        energy = physics = chip = 0.0
        drive = servos.drive
        push, self._push = self._push, None
        t0 = clock()
        for _ in range(substeps):
            if servos.due():
                drive = servos.update_from_states(get_states(robot, joints, physicsClientId=c))
                energy += servos.power * hold
            set_motors(robot, joints, mode, forces=drive, physicsClientId=c)
            if push is not None:  # PyBullet clears external forces after each step: this one lasts one
                centre = pb.getBasePositionAndOrientation(robot, physicsClientId=c)[0]
                pb.applyExternalForce(robot, -1, push, centre, pb.WORLD_FRAME, physicsClientId=c)
                push = None
            t1 = clock()
            step(physicsClientId=c)
            t2 = clock()
            chip += t1 - t0
            physics += t2 - t1
            servos.tick()
            t0 = t2  # one clock reading ends the physics step and starts the next chip interval
        self.physics_time += physics
        self.chip_time += chip
        return energy

    def render(self, mode: str, target: list[float]) -> np.ndarray | None:
        """Point the GUI's camera at `target` ('human'), or return a 240x320 RGB image of it
        ('rgb_array', PyBullet's software renderer)."""
        c = self.client
        if mode == "human":
            pb.resetDebugVisualizerCamera(0.8, 45, -25, target, physicsClientId=c)
            return None
        view = pb.computeViewMatrixFromYawPitchRoll(target, 0.8, 60, -20, 0, 2, physicsClientId=c)
        proj = pb.computeProjectionMatrixFOV(60, 4 / 3, 0.05, 10.0, physicsClientId=c)
        _, _, rgba, _, _ = pb.getCameraImage(320, 240, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=c)
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[:, :, :3]

    def close(self) -> None:
        """Disconnect through the BulletClient, which marks itself closed: a bare disconnect would
        let its destructor later disconnect whichever new world reused the client id."""
        if self.bullet._client >= 0:
            try:
                self.bullet.disconnect()
            except pb.error:
                pass
