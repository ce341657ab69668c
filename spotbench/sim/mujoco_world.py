"""One MuJoCo world: the SpotMicro, its ground and its servos, behind the same interface as PyBullet's
(spotbench.sim.engine.SimWorld).

The model is generated, never written by hand: `mujoco.MjSpec` reads the URDF that
spotbench.robot.urdf writes from spotbench.robot.spec (the one source of numbers), and `build_spec`
adds what a URDF cannot say: a free joint under the base, each servo's reflected rotor inertia as the
joint's armature, the motor as an actuator, the ground, and collision filtering (robot against
ground only, as in PyBullet without self-collision). tests/test_mujoco.py checks the compiled model
against spec and against PyBullet's model of the same URDF.

The servo, split between Python and MuJoCo:

- the servo chip, the same code as PyBullet's (spotbench.sim.servo.ServoBank: transport delay,
  target limits, deadband, the position loop and its duty, the current limit at each update), runs at
  its 250 Hz; its output, the duty u in [-1, 1], is the actuator's control, held between updates;
- the motor's torque-speed line is an affine actuator, force = tau_s(V)*u - (tau_s/w0)*qd, whose
  velocity term MuJoCo integrates implicitly (integrator implicitfast), clamped to +-tau_s(V) at every
  physics step (the current limit, which PyBullet can check only at the chip's updates);
- the randomized viscous friction b is the joint's damping, also implicit; the rotor's inertia is the
  joint's armature: exact, where PyBullet has to add it to the child link's inertia.

So MuJoCo needs one Python call per chip update (4 physics steps), where PyBullet needs one per
physics step. Every modelling choice here is one MJX also supports (docs/simulator.md lists what an
MJX port would still need).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from spotbench.robot import spec
from spotbench.robot.urdf import URDF_PATH
from spotbench.sim.config import PhysicsConfig, TerrainConfig
from spotbench.sim.heightfield import HeightGrid
from spotbench.sim.perturbations import PerturbationConfig, base_com_offset
from spotbench.sim.randomization import PhysicsDraw
from spotbench.sim.servo import ServoBank
from spotbench.sim.state import RobotState, contact_slip_speed

GROUND_FRICTION = 0.0
"""MuJoCo takes the larger of two geoms' friction coefficients (PyBullet multiplies them): with the
ground at 0 the foot's (randomized) coefficient is the contact's, as with PyBullet's ground of 1."""
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 0
"""The robot's geoms collide with the ground (conaffinity 1) and never with each other."""
HFIELD_BASE = 0.05
"""Depth of the height field's solid base below z = 0 (m)."""
CONTACT_TIME_CONSTANT = 0.005
"""solref's time constant of every contact (s): MuJoCo's default 0.02 lets a 2.4 kg robot on 1.2 cm
feet sink and creep (open-loop gait: slip 0.27 m/s against PyBullet's 0.03); 5 ms, still over the
2 physics steps MuJoCo asks for, holds the feet (docs/simulator.md)."""
IMPRATIO = 10.0
"""Friction-to-normal impedance ratio: MuJoCo's recommendation against creep of soft frictional
contacts, with the pyramidal cone (the one every MJX version supports)."""


def link_keys() -> list[tuple[int, str]]:
    """(link key, link name) in the URDF's order: -1 the base, then each joint's child link, which
    is PyBullet's link index. Both engines key masses and friction this way, so that one seed
    draws the same physical parameters for the same links."""
    keys = [(-1, "base")]
    for leg in spec.LEG_NAMES:
        for part in ("shoulder", "upper", "lower", "foot"):
            keys.append((len(keys) - 1, f"{leg}_{part}"))
    return keys


def build_spec(
    terrain: TerrainConfig, physics: PhysicsConfig, grid: HeightGrid | None = None, fixed_base: float | None = None
) -> mujoco.MjSpec:
    """The MuJoCo model of the robot on `terrain`, from the generated URDF; with `fixed_base` a
    height (m), the base is welded there instead of free (a servo bench: the legs in the air)."""
    s = mujoco.MjSpec.from_file(str(URDF_PATH))
    s.modelname = "spotmicro"
    s.compiler.fusestatic = False  # keep the feet as bodies: their own mass draw, as in PyBullet
    s.compiler.discardvisual = True
    s.option.timestep = physics.dt
    s.option.gravity = [0.0, 0.0, -spec.GRAVITY]
    s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    s.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    s.option.impratio = IMPRATIO
    if fixed_base is None:
        s.body("base").add_freejoint(name="root")
    else:
        s.body("base").pos = [0.0, 0.0, fixed_base]
    rating = spec.SERVO
    stall = rating.stall_torque_at(spec.NOMINAL_BATTERY_VOLTAGE)
    emf = stall / rating.no_load_speed_at(spec.NOMINAL_BATTERY_VOLTAGE)
    for leg in spec.LEG_NAMES:
        for kind in spec.JOINT_KINDS:
            name = f"{leg}_{kind}"
            joint = s.joint(name)
            joint.armature = rating.armature
            joint.damping = [0.0, 0.0, 0.0]
            joint.frictionloss = 0.0
            s.add_actuator(
                name=name,
                target=name,
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                gainprm=[stall] + [0.0] * 9,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                biasprm=[0.0, 0.0, -emf] + [0.0] * 7,
                ctrllimited=True,
                ctrlrange=[-1.0, 1.0],
                forcelimited=True,
                forcerange=[-stall, stall],
            )
    for geom in s.geoms:
        geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
        geom.condim = 3
        geom.solref = [CONTACT_TIME_CONSTANT, 1.0]
    world = s.worldbody
    if terrain.kind == "flat":
        world.add_geom(
            name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0], friction=[GROUND_FRICTION, 0, 0]
        )
    else:
        grid = grid or HeightGrid(terrain)
        cell = terrain.cell_size
        half_x, half_y = 0.5 * (grid.rows - 1) * cell, 0.5 * (grid.cols - 1) * cell
        s.add_hfield(
            name="rough",
            size=[half_x, half_y, max(terrain.amplitude, 1e-6), HFIELD_BASE],
            nrow=grid.cols,
            ncol=grid.rows,
            userdata=_normalized(grid).tolist(),
        )
        world.add_geom(
            name="ground",
            type=mujoco.mjtGeom.mjGEOM_HFIELD,
            hfieldname="rough",
            pos=[grid.START_X + half_x, 0.0, 0.0],
            friction=[GROUND_FRICTION, 0, 0],
        )
    ground = s.geom("ground")
    ground.contype, ground.conaffinity, ground.condim = 0, 1, 3
    ground.solref = [CONTACT_TIME_CONSTANT, 1.0]
    return s


def _normalized(grid: HeightGrid) -> np.ndarray:
    """The grid's heights as MuJoCo stores them: in [0, 1] of the field's elevation, row-major with
    rows along y (grid.heights is already (cols along y, rows along x))."""
    amplitude = max(grid.config.amplitude, 1e-6)
    return np.clip(grid.heights / amplitude, 0.0, 1.0).reshape(-1)


class MujocoTerrain(HeightGrid):
    """The ground in one MuJoCo model: a plane, or a height field whose data is replaced in place at
    every reset (no growth, the same draws as PyBullet's for the same seed)."""

    def __init__(self, model: mujoco.MjModel, config: TerrainConfig, grid: HeightGrid) -> None:
        super().__init__(config)
        self.heights = grid.heights
        self.model = model
        self.geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        self._hfield = -1 if config.kind == "flat" else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "rough")

    def regenerate(self, rng: np.random.Generator) -> None:
        """New random heights (rough ground only; a flat ground stays flat)."""
        if self.draw(rng):
            adr = self.model.hfield_adr[self._hfield]
            data = _normalized(self)
            self.model.hfield_data[adr : adr + data.size] = data


class MujocoWorld:
    """The simulated robot on its ground, in its own MuJoCo model and data."""

    engine = "mujoco"

    def __init__(
        self,
        terrain: TerrainConfig,
        physics: PhysicsConfig,
        gui: bool = False,
        fixed_base: float | None = None,
        perturbations: PerturbationConfig | None = None,
    ) -> None:
        perturbations = perturbations or PerturbationConfig()
        self.physics = physics
        self.fixed_base = fixed_base
        """None: the robot is free (the environment); a height: the base welded there (a bench)."""
        grid = HeightGrid(terrain)
        self.spec = build_spec(terrain, physics, grid, fixed_base)
        self.model = m = self.spec.compile()
        self.data = d = mujoco.MjData(m)
        self.terrain = MujocoTerrain(m, terrain, grid)
        body = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for _, name in link_keys()}
        self._body = {key: body[name] for key, name in link_keys()}
        """Link key -> MuJoCo body id."""
        self.robot = self._body[-1]
        if perturbations.com_shift != 0.0:
            m.body_ipos[self.robot] += base_com_offset(perturbations)
        self.links = [key for key, _ in link_keys()]
        self.foot_links = [key for key, name in link_keys() if name.endswith("_foot")]
        self.joint_ids = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_{kind}")
            for leg in spec.LEG_NAMES
            for kind in spec.JOINT_KINDS
        ]
        self._qadr = np.array([m.jnt_qposadr[j] for j in self.joint_ids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in self.joint_ids])
        actuators = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{leg}_{kind}")
            for leg in spec.LEG_NAMES
            for kind in spec.JOINT_KINDS
        ]
        assert actuators == list(range(spec.NUM_JOINTS))
        self._foot_body = [self._body[k] for k in self.foot_links]
        self._foot_geom = [int(np.flatnonzero(m.geom_bodyid == b)[0]) for b in self._foot_body]
        self._geom_foot = {g: i for i, g in enumerate(self._foot_geom)}
        self._base_geoms = set(np.flatnonzero(m.geom_bodyid == self.robot).tolist())
        self.nominal_masses = {key: float(m.body_mass[b]) for key, b in self._body.items()}
        self.nominal_inertia = {key: m.body_inertia[b].copy() for key, b in self._body.items()}
        self._link_armature = {key: np.zeros(3) for key in self._body}
        """Armature carried on link inertias instead (armature_on_links; zero normally)."""
        self.servos = ServoBank(
            spec.SERVO, spec.JOINT_LIMITS_LOWER, spec.JOINT_LIMITS_UPPER, physics.dt, perturbations.torque_scale
        )
        self.set_supply(spec.NOMINAL_BATTERY_VOLTAGE, 0.0)
        self._push: np.ndarray | None = None
        """A push's force (N, world frame) for the next physics step (SimWorld.push)."""
        self._force = np.zeros(6)
        self._velocity = np.zeros(6)
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None
        self.physics_time = 0.0
        """Wall-clock seconds spent inside MuJoCo (mj_step, and the mj_forward that reads the state)."""
        self.chip_time = 0.0
        """Wall-clock seconds of the step loop outside mj_step: the servo chip's updates (reading the
        joints, the chip's loop, writing the actuators' controls)."""
        mujoco.mj_forward(m, d)
        if gui:
            self._open_viewer()

    @property
    def last_torque(self) -> np.ndarray:
        """Total servo torques (12) at the last servo-chip update."""
        return np.array(self.servos.torque)

    # --- physical parameters ----------------------------------------------------------------
    def apply_physics(self, draw: PhysicsDraw) -> None:
        """Write an episode's physical parameters into the MuJoCo model and the servos: each link's
        mass and its inertia scaled with it, each foot's friction, battery voltage and damping."""
        m = self.model
        for key, mass in draw.link_masses.items():
            m.body_mass[self._body[key]] = mass
        for key, nominal in self.nominal_inertia.items():
            m.body_inertia[self._body[key]] = nominal * draw.inertia_scale.get(key, 1.0) + self._link_armature[key]
        for key, mu in draw.foot_friction.items():
            m.geom_friction[self._foot_geom[self.foot_links.index(key)], 0] = mu
        self.set_supply(draw.battery_voltage, draw.motor_damping)
        mujoco.mj_setConst(m, self.data)

    def armature_on_links(self) -> None:
        """For comparison only: move each servo's armature from its joint onto its child link's
        inertia (about the joint axis and the link's z), which is how PyBullet, having no joint
        armature, must carry it (spotbench.sim.world). The engines' remaining differences in the
        servo step response and the gait are then what this placement explains
        (docs/simulator.md)."""
        m, armature = self.model, spec.SERVO.armature
        m.dof_armature[self._dadr] = 0.0
        for i, joint in enumerate(self.joint_ids):
            body = m.jnt_bodyid[joint]
            axis = spec.JOINT_AXES[i % spec.JOINTS_PER_LEG]
            # Principal axes may be permuted (body_iquat); y and z get the same addition, x only
            # on the abduction's shoulder, whose inertial frame MuJoCo keeps.
            key = next(k for k, b in self._body.items() if b == body)
            self._link_armature[key][axis] += armature
            self._link_armature[key][2] += armature
        for key, b in self._body.items():
            m.body_inertia[b] = self.nominal_inertia[key] + self._link_armature[key]
        mujoco.mj_setConst(m, self.data)

    def set_supply(self, voltage: float, damping: float) -> None:
        """Battery voltage into the servo chip and the motor actuators (stall torque, back-EMF,
        current limit); the viscous damping into the joints."""
        servos, m = self.servos, self.model
        servos.set_supply(voltage, damping)
        m.actuator_gainprm[:, 0] = servos.stall_torque
        m.actuator_biasprm[:, 2] = -servos.back_emf_damping
        m.actuator_forcerange[:, 0] = -servos.stall_torque
        m.actuator_forcerange[:, 1] = servos.stall_torque
        m.dof_damping[self._dadr] = servos.damping

    # --- state ------------------------------------------------------------------------------
    def reset_robot(self, position: np.ndarray, orientation: np.ndarray, joint_angles: np.ndarray) -> None:
        """Teleport the robot, at rest, with the servos holding `joint_angles`. Everything in the
        data (warm start, controls, time, contacts) is cleared first: the episode depends on nothing
        that ran before."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if self.fixed_base is None:
            x, y, z, w = (float(v) for v in orientation)
            d.qpos[0:3] = position
            d.qpos[3:7] = [w, x, y, z]
        d.qpos[self._qadr] = joint_angles
        self.servos.reset(joint_angles)
        mujoco.mj_forward(m, d)

    def state(self) -> RobotState:
        """One reading of base, joints and ground contacts, at the current positions and
        velocities (an mj_forward brings contacts and forces up to date with them)."""
        m, d = self.model, self.data
        t0 = time.perf_counter()
        mujoco.mj_forward(m, d)
        self.physics_time += time.perf_counter() - t0
        base = self.robot
        w, x, y, z = d.xquat[base].tolist()
        rotation = d.xmat[base].reshape(3, 3).copy()
        free = self.fixed_base is None
        contact, slip, body_hit = self._contacts()
        return RobotState(
            position=d.xpos[base].copy(),
            orientation=np.array([x, y, z, w]),
            rotation=rotation,
            linear_velocity=d.qvel[0:3].copy() if free else np.zeros(3),
            angular_velocity=rotation @ d.qvel[3:6] if free else np.zeros(3),
            joint_angles=d.qpos[self._qadr],
            joint_speeds=d.qvel[self._dadr],
            foot_contact=contact,
            foot_slip=slip,
            body_contact=body_hit,
        )

    def _contacts(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """Feet pressing on the ground (positive normal force), their contact points' tangential
        speeds (the one carrying the most force where a foot has several), and whether the body
        touches the ground."""
        m, d = self.model, self.data
        n_feet = len(self._foot_geom)
        contact = np.zeros(n_feet, dtype=bool)
        slip = np.zeros(n_feet)
        body_hit = False
        best: dict[int, tuple[float, int]] = {}
        ground, force = self.terrain.geom, self._force
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            other = g2 if g1 == ground else (g1 if g2 == ground else -1)
            if other < 0:
                continue
            foot = self._geom_foot.get(other)
            if foot is None:
                body_hit = body_hit or other in self._base_geoms
                continue
            mujoco.mj_contactForce(m, d, i, force)
            if force[0] > 0.0 and (foot not in best or force[0] > best[foot][0]):
                best[foot] = (float(force[0]), i)
        velocity = self._velocity
        for foot, (_, i) in best.items():
            c = d.contact[i]
            body = self._foot_body[foot]
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
            contact[foot] = True
            slip[foot] = contact_slip_speed(
                d.xipos[body].tolist(), velocity[3:6].tolist(), velocity[0:3].tolist(), c.pos.tolist(), c.frame[:3]
            )
        return contact, slip, body_hit

    def foot_positions(self) -> np.ndarray:
        """World positions (4, 3) of the foot centres."""
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos[self._foot_body].copy()

    # --- stepping ---------------------------------------------------------------------------
    def command(self, joint_targets: np.ndarray) -> None:
        """Send the servos new position targets (12, rad); they act after the servo's delay."""
        self.servos.command(joint_targets)

    def push(self, impulse: np.ndarray) -> None:
        """Push the body with `impulse` (N·s, world frame) at its mass centre: a force of impulse / dt
        during the next physics step."""
        self._push = np.asarray(impulse, dtype=float) / self.physics.dt

    def step(self, substeps: int) -> float:
        """Advance `substeps` physics steps with the servo chip in the loop: at each chip update the
        joints are read and the new duty becomes the actuators' control; MuJoCo then runs the
        physics steps up to the next update in one call. Returns the mechanical energy the servos
        delivered, sum |tau * qd| * dt (J), evaluated at the chip updates."""
        m, d, servos = self.model, self.data, self.servos
        every = servos.update_steps
        hold = every * self.physics.dt
        qadr, dadr = self._qadr, self._dadr
        energy = physics = chip = 0.0
        done = 0
        step, clock = mujoco.mj_step, time.perf_counter
        push, self._push = self._push, None
        t0 = clock()
        while done < substeps:
            if servos.due():
                drive = servos.update_from_states(zip(d.qpos[qadr].tolist(), d.qvel[dadr].tolist()))
                d.ctrl[:] = drive
                d.ctrl /= servos.stall_torque
                energy += servos.power * hold
            n = min(servos.steps_to_update(), substeps - done)
            if push is not None:  # one physics step with the push's force, then none
                d.xfrc_applied[self.robot, :3] = push
                step(m, d, 1)
                d.xfrc_applied[self.robot, :3] = 0.0
                servos.tick(1)
                done += 1
                n -= 1
                push = None
            t1 = clock()
            step(m, d, n)
            t2 = clock()
            chip += t1 - t0
            physics += t2 - t1
            servos.tick(n)
            done += n
            t0 = t2  # one clock reading ends the physics steps and starts the next chip interval
        self.physics_time += physics
        self.chip_time += chip
        return energy

    # --- display ----------------------------------------------------------------------------
    def _open_viewer(self) -> None:
        try:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.model, self.data)
        except Exception as exc:  # no display, no GL: one line, not a traceback
            raise RuntimeError(f"cannot open MuJoCo's viewer here ({exc}); use render_mode='rgb_array'") from None

    def render(self, mode: str, target: list[float]) -> np.ndarray | None:
        """Sync the viewer ('human'), or return a 240x320 RGB image looking at `target`."""
        if mode == "human":
            if self._viewer is not None:
                self._viewer.cam.lookat[:] = target
                self._viewer.sync()
            return None
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.model, 240, 320)
            except Exception as exc:
                raise RuntimeError(f"MuJoCo cannot render offscreen ({exc}): set MUJOCO_GL=egl or osmesa") from None
        camera = mujoco.MjvCamera()
        camera.lookat[:] = target
        camera.distance, camera.azimuth, camera.elevation = 0.8, 60.0, -20.0
        self._renderer.update_scene(self.data, camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
