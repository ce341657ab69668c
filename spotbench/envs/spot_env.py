"""The Gymnasium SpotMicro environment: robot + gait + simulation, with the paper's observation,
action and reward (eq. 5).

Observation (float32), in this order:
  roll, pitch, gyro x y z, accel x y z    IMU, noisy                                (8)
  leg phases FL FR BL BR in [0, 1)        the gait generator's clock                 (4)
  foot contacts FL FR BL BR (0/1)         switches, noisy; absent without contact    (4)
  [joint angles (12), joint speeds (12)]  only with joint_observations (a deviation)
Action: Box(-1, 1, (14,)), see spotbench.gait.bezier. Out-of-range values are clipped; a
non-finite value raises ValueError naming its index.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as pb

from spotbench.envs.config import EnvConfig, scenario
from spotbench.gait.bezier import ACTION_DIM, NUM_LEGS, BezierGait
from spotbench.robot import spec
from spotbench.robot.kinematics import hip_to_body, legs_ik, stand_feet
from spotbench.sim import randomization
from spotbench.sim.sensors import Imu, read_contacts, roll_pitch
from spotbench.sim.world import World

IMU_DIM = 8
PAPER_OBS_DIM = IMU_DIM + 2 * NUM_LEGS
"""Table 1's 16: IMU (8), leg phases (4), foot contacts (4)."""
NOMINAL_FOOT_FRICTION = 1.0
REWARD_TERMS = ("forward", "posture", "smoothness", "energy", "slip", "fall")
_STAND_FEET_XY = [(float(x), float(y)) for x, y, _ in hip_to_body(stand_feet())]
"""Where the feet stand at the spawn point: the spawn height clears the ground under them."""


def observation_dim(contact_sensing: bool, joint_observations: bool) -> int:
    """Length of the observation vector for a sensing configuration."""
    return PAPER_OBS_DIM - (0 if contact_sensing else NUM_LEGS) + (2 * spec.NUM_JOINTS if joint_observations else 0)


GYRO_FULL_SCALE = np.radians(2000.0)
"""MPU-6050 full scale: +-2000 deg/s and +-16 g; readings saturate there."""
ACCEL_FULL_SCALE = 16 * 9.81
JOINT_SPEED_FULL_SCALE = 100.0


def observation_bounds(contact_sensing: bool, joint_observations: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-value bounds of the observation: the sensors' full-scale ranges."""
    high = [np.pi, np.pi / 2] + [GYRO_FULL_SCALE] * 3 + [ACCEL_FULL_SCALE] * 3
    low = [-v for v in high] + [0.0] * NUM_LEGS
    high += [1.0] * NUM_LEGS
    if contact_sensing:
        low += [0.0] * NUM_LEGS
        high += [1.0] * NUM_LEGS
    if joint_observations:
        low += list(spec.JOINT_LIMITS_LOWER - np.pi) + [-JOINT_SPEED_FULL_SCALE] * spec.NUM_JOINTS
        high += list(spec.JOINT_LIMITS_UPPER + np.pi) + [JOINT_SPEED_FULL_SCALE] * spec.NUM_JOINTS
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


class SpotMicroEnv(gym.Env):
    """SpotMicro trotting forward (+x) under a policy that modulates a Bezier gait."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        terrain: str = "flat",
        contact_sensing: bool = True,
        randomize: bool = True,
        render_mode: str | None = None,
        config: EnvConfig | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = config if config is not None else scenario(terrain, contact_sensing, randomize, **overrides)
        cfg = self.config
        self.render_mode = render_mode
        self.dt = cfg.control_dt
        """Control period in seconds (one env step)."""
        self.world = World(cfg.terrain, cfg.physics, gui=render_mode == "human")
        self.bullet = self.world.bullet
        self.robot = self.world.robot
        self.gait = BezierGait(cfg.gait)
        self.imu = Imu(cfg.noise)
        low, high = observation_bounds(cfg.contact_sensing, cfg.joint_observations)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._obs_low, self._obs_high = low, high
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._draw = randomization.nominal_draw(self.world.nominal_masses, self.world.foot_links, spec.NOMINAL_BATTERY_VOLTAGE, NOMINAL_FOOT_FRICTION)
        self._steps = 0
        self._lower = spec.JOINT_LIMITS_LOWER - cfg.termination.joint_margin
        self._upper = spec.JOINT_LIMITS_UPPER + cfg.termination.joint_margin

    # --- introspection ----------------------------------------------------------------------
    def physics_params(self) -> dict[str, Any]:
        """This episode's physical parameters: link_masses and foot_friction (PyBullet link index
        -> value, -1 the base), battery_voltage (V), motor_damping (N·m·s/rad)."""
        return self._draw.as_dict()

    # --- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """New episode: new terrain heights and physics draw, robot at rest in the gait's first
        pose. options: `orientation` (base quaternion x y z w) and `position` override the spawn."""
        super().reset(seed=seed)
        rng, cfg, world = self.np_random, self.config, self.world
        world.terrain.regenerate(rng)
        if cfg.randomize:
            self._draw = randomization.draw(cfg.randomization, rng, world.nominal_masses, world.foot_links)
        world.apply_physics(self._draw)
        self.gait.reset()
        self._action = np.zeros(ACTION_DIM)
        angles = legs_ik(self.gait.foot_targets(self._action))
        options = options or {}
        ground = max(world.terrain.height_at(x, y) for x, y in _STAND_FEET_XY)
        position = np.asarray(options.get("position", [0.0, 0.0, ground + spec.STAND_FOOT_HEIGHT + spec.FOOT_RADIUS + 0.003]), dtype=float)
        orientation = np.asarray(options.get("orientation", [0.0, 0.0, 0.0, 1.0]), dtype=float)
        world.reset_robot(position, orientation, angles)
        self.imu.reset(rng)
        self._steps = 0
        self._lin_vel = np.zeros(3)
        self._qd = np.zeros(spec.NUM_JOINTS)
        self._x = float(position[0])
        self._start_x = self._x
        obs, _ = self._observe(np.zeros(3))
        return obs, {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have {ACTION_DIM} values, got shape {np.shape(action)}")
        if not np.isfinite(a).all():
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ValueError(f"action[{bad}] is {a[bad]}: actions must be finite")
        a = np.clip(a, -1.0, 1.0)
        cfg, world, w = self.config, self.world, self.config.reward
        self.gait.advance(self.dt, a)
        world.servos.command(legs_ik(self.gait.foot_targets(a)))
        work = world.step(cfg.substeps)
        self._steps += 1

        pos, orn, lin, ang = world.base_state()
        lin_acc = (lin - self._lin_vel) / self.dt
        self._lin_vel = lin
        obs, (roll, pitch, q, qd, contacts, body_hit) = self._observe(lin_acc, orn, ang)
        qdd = (qd - self._qd) / self.dt
        self._qd = qd
        feet_v = world.foot_velocities()
        slip = float(np.hypot(feet_v[contacts, 0], feet_v[contacts, 1]).sum())
        v_x = (float(pos[0]) - self._x) / self.dt  # mean base velocity along +x over this step
        self._x = float(pos[0])
        metrics = {
            "forward_velocity": v_x,
            "roll": roll,
            "pitch": pitch,
            "joint_acc_sq": float(qdd @ qdd),
            "action_sq": float(a @ a),
            "slip_speed": slip,
            "stance_feet": int(contacts.sum()),
            "mech_power": work / self.dt,
            "distance": self._x - self._start_x,
            "height": float(pos[2]) - world.terrain.height_at(float(pos[0]), float(pos[1])),
        }
        t = cfg.termination
        fell = body_hit or abs(roll) > t.max_tilt or abs(pitch) > t.max_tilt or metrics["height"] < t.min_height
        joint_violation = bool(np.any(q < self._lower) or np.any(q > self._upper))
        terminated = bool(fell or joint_violation)
        terms = {
            "forward": w.forward * v_x,
            "posture": -w.posture * (abs(roll) + abs(pitch)),
            "smoothness": -w.smoothness * metrics["joint_acc_sq"],
            "energy": -w.energy * metrics["action_sq"],
            "slip": -w.slip * slip,
            "fall": -w.fall if terminated else 0.0,
        }
        reward = float(sum(terms.values()))
        truncated = (not terminated) and self._steps >= cfg.horizon
        info = {"reward_terms": terms, "metrics": metrics, "fell": bool(fell), "joint_violation": joint_violation}
        return obs, reward, terminated, truncated, info

    def _observe(self, lin_acc: np.ndarray, orn: np.ndarray | None = None, ang: np.ndarray | None = None):
        world, cfg, rng = self.world, self.config, self.np_random
        if orn is None:
            _, orn, _, ang = world.base_state()
        rotation = world.rotation(orn)
        q, qd = world.joint_state()
        contacts, body_hit = world.ground_contacts()
        imu = self.imu.read(rotation, ang, lin_acc, rng)
        parts = [imu, self.gait.leg_phases]
        if cfg.contact_sensing:
            parts.append(read_contacts(contacts, cfg.noise.contact_flip, rng))
        if cfg.joint_observations:
            parts += [q, qd]
        roll, pitch = roll_pitch(rotation)
        obs = np.concatenate(parts).astype(np.float32)
        np.clip(obs, self._obs_low, self._obs_high, out=obs)  # sensors saturate at full scale
        return obs, (roll, pitch, q, qd, contacts, body_hit)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        pos, _, _, _ = self.world.base_state()
        c = self.world.client
        if self.render_mode == "human":
            pb.resetDebugVisualizerCamera(0.8, 45, -25, list(pos), physicsClientId=c)
            return None
        view = pb.computeViewMatrixFromYawPitchRoll(list(pos), 0.8, 60, -20, 0, 2, physicsClientId=c)
        proj = pb.computeProjectionMatrixFOV(60, 4 / 3, 0.05, 10.0, physicsClientId=c)
        _, _, rgba, _, _ = pb.getCameraImage(320, 240, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=c)
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[:, :, :3]

    def close(self) -> None:
        self.world.close()

