"""The Gymnasium SpotMicro environment: robot + gait + simulation, with the paper's observation,
action and reward (eq. 5).

Observation (float32), in this order:
  roll, pitch, gyro x y z, accel x y z    IMU, noisy                                (8)
  leg phases FL FR BL BR in [0, 1)        the gait generator's clock                 (4)
  foot contacts FL FR BL BR (0/1)         switches, noisy; absent without contact    (4)
  [joint angles (12), joint speeds (12)]  only with joint_observations (a deviation)
  [previous action (14)]                  only with last_action_observation (a deviation)
  [command vx, vy, wz (3)]                only with commands (issue 41): m/s, m/s, rad/s, the
                                          command asked for, bounded by the training ranges
Action: Box(-1, 1, (14,)), see spotbench.gait.bezier. Out-of-range values are clipped; a
non-finite value raises ValueError naming its index.

With commands on (EnvConfig.commands, docs/steering.md) the gait steers to the command, the
reward tracks it (CommandConfig: tracking terms instead of eq. 5's forward term) and the info
carries the command and the achieved body velocity; with commands off nothing of this runs, and
the environment computes exactly what it did before commands existed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from spotbench.envs.commands import CommandSchedule, command_metrics
from spotbench.envs.config import EnvConfig, TerminationConfig, reward_term_names, scenario
from spotbench.envs.delays import DelayLine, StuckReadings
from spotbench.fused import sum_of_squares
from spotbench.gait.action_filter import ActionFilter
from spotbench.gait.bezier import ACTION_DIM, NUM_LEGS, BezierGait
from spotbench.gait.command import COMMAND_DIM, Command
from spotbench.robot import spec
from spotbench.robot.kinematics import hip_to_body, legs_ik, stand_feet
from spotbench.sim import randomization
from spotbench.sim.engine import make_world
from spotbench.sim.heightfield import field_extent
from spotbench.sim.perturbations import PERTURBATION_STREAM, Pushes, physics_draw, scaled_noise, scaled_terrain
from spotbench.sim.sensors import Imu, read_contacts, roll_pitch
from spotbench.sim.state import RobotState

IMU_DIM = 8
PAPER_OBS_DIM = IMU_DIM + 2 * NUM_LEGS
"""Table 1's 16: IMU (8), leg phases (4), foot contacts (4)."""
NOMINAL_FOOT_FRICTION = 1.0
_STAND_FEET_XY = [(float(x), float(y)) for x, y, _ in hip_to_body(stand_feet())]
"""Where the feet stand at the spawn point: the spawn height clears the ground under them."""
EDGE_MARGIN = 0.4
"""With commands on, an episode on rough ground is truncated (not a fall) when the body centre
comes this close (m) to the height field's edge: half the body (0.14 m) plus a leg's reach ahead
(0.17 m) and some. A steered robot may walk anywhere (0.3 m/s for 10 s is 3 m), and the field
ends 1.5 m to either side; the paper's task walks +x, 8 m of ground ahead, and never needs it."""


def observation_dim(
    contact_sensing: bool, joint_observations: bool, last_action: bool = False, commands: bool = False
) -> int:
    """Length of the observation vector for a sensing configuration."""
    ranges = ((0.0, 0.0),) * COMMAND_DIM if commands else None
    return len(observation_bounds(contact_sensing, joint_observations, last_action, ranges)[0])


GYRO_FULL_SCALE = np.radians(2000.0)
"""MPU-6050 full scale: +-2000 deg/s and +-16 g; readings saturate there."""
ACCEL_FULL_SCALE = 16 * spec.GRAVITY
JOINT_SPEED_FULL_SCALE = 100.0


def observation_bounds(
    contact_sensing: bool,
    joint_observations: bool,
    last_action: bool = False,
    command_ranges: tuple[tuple[float, float], ...] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-value bounds of the observation: the sensors' full-scale ranges; with command_ranges
    ((low, high) of vx, vy, wz: CommandConfig.ranges), the command's training ranges last."""
    high = [np.pi, np.pi / 2] + [GYRO_FULL_SCALE] * 3 + [ACCEL_FULL_SCALE] * 3
    low = [-v for v in high] + [0.0] * NUM_LEGS
    high += [1.0] * NUM_LEGS
    if contact_sensing:
        low += [0.0] * NUM_LEGS
        high += [1.0] * NUM_LEGS
    if joint_observations:
        low += list(spec.JOINT_LIMITS_LOWER - np.pi) + [-JOINT_SPEED_FULL_SCALE] * spec.NUM_JOINTS
        high += list(spec.JOINT_LIMITS_UPPER + np.pi) + [JOINT_SPEED_FULL_SCALE] * spec.NUM_JOINTS
    if last_action:
        low += [-1.0] * ACTION_DIM
        high += [1.0] * ACTION_DIM
    if command_ranges is not None:
        low += [float(lo) for lo, _ in command_ranges]
        high += [float(hi) for _, hi in command_ranges]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


@dataclass(frozen=True)
class StepContext:
    """What a step's metrics need besides the new state: the previous state, the action and
    where the episode started."""

    previous: RobotState
    action: np.ndarray
    dt: float
    start_x: float
    ground_height: float
    """Ground height under the base now."""
    servo_work: float
    """Mechanical energy the servos delivered during the step (J)."""


def step_metrics(state: RobotState, ctx: StepContext) -> dict[str, float]:
    """The raw per-step quantities behind the reward terms and the paper's metrics."""
    roll, pitch = roll_pitch(state.rotation)
    qdd = (state.joint_speeds - ctx.previous.joint_speeds) / ctx.dt
    a = ctx.action
    return {
        "forward_velocity": float(state.position[0] - ctx.previous.position[0]) / ctx.dt,
        "roll": roll,
        "pitch": pitch,
        "tilt": abs(roll) + abs(pitch),
        "joint_acc_sq": sum_of_squares(qdd),  # qdd @ qdd, the same bits on every CPU (spotbench.fused)
        "action_sq": sum_of_squares(a),
        "slip_speed": float(state.foot_slip.sum()),
        "stance_feet": int(state.foot_contact.sum()),
        "mech_power": ctx.servo_work / ctx.dt,
        "distance": float(state.position[0]) - ctx.start_x,
        "height": float(state.position[2]) - ctx.ground_height,
    }


def has_fallen(state: RobotState, metrics: dict[str, float], t: TerminationConfig) -> bool:
    """Tilt or body height past its threshold, or the body touching the ground."""
    tilted = abs(metrics["roll"]) > t.max_tilt or abs(metrics["pitch"]) > t.max_tilt
    return bool(state.body_contact or tilted or metrics["height"] < t.min_height)


@functools.cache
def _joint_bounds(margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits widened by the termination margin, computed once per margin."""
    return spec.JOINT_LIMITS_LOWER - margin, spec.JOINT_LIMITS_UPPER + margin


def joint_limit_violated(state: RobotState, t: TerminationConfig) -> bool:
    """A joint more than the margin past its limit."""
    lower, upper = _joint_bounds(t.joint_margin)
    q = state.joint_angles
    return bool(np.any(q < lower) or np.any(q > upper))


def _info(terms: dict[str, float], metrics: dict[str, float], fell: bool, joint_violation: bool) -> dict[str, Any]:
    return {"reward_terms": terms, "metrics": metrics, "fell": fell, "joint_violation": joint_violation}


def _sensor_mask(config: EnvConfig) -> np.ndarray:
    """Which observation values are sensor readings (what a stuck sensor holds): all but the gait's
    own phase clock, the previous action and the command, which the controller knows without
    sensing."""
    mask = np.ones(
        observation_dim(
            config.contact_sensing, config.joint_observations, config.last_action_observation, config.commands
        ),
        bool,
    )
    mask[IMU_DIM : IMU_DIM + NUM_LEGS] = False
    end = mask.size - (COMMAND_DIM if config.commands else 0)
    if config.last_action_observation:
        mask[end - ACTION_DIM : end] = False
    mask[end:] = False
    return mask


class SpotMicroEnv(gym.Env):
    """SpotMicro trotting forward (+x) under a policy that modulates a Bezier gait.

    Configure it one way: either the scenario keywords (terrain, contact_sensing, randomize and
    any EnvConfig field as a keyword), or a whole `config`, not both."""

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
        if config is not None and (overrides or (terrain, contact_sensing, randomize) != ("flat", True, True)):
            raise ValueError(
                "pass either config= or the scenario keywords (terrain, contact_sensing, randomize, ...), not both"
            )
        self.config = config if config is not None else scenario(terrain, contact_sensing, randomize, **overrides)
        cfg = self.config
        self.render_mode = render_mode
        self.dt = cfg.control_dt
        """Control period in seconds (one env step)."""
        self.metadata = {**self.metadata, "render_fps": round(1.0 / cfg.control_dt)}
        p = cfg.perturbations
        terrain = scaled_terrain(cfg.terrain, p.rough_amplitude_scale)
        self.world = make_world(cfg.engine, terrain, cfg.physics, gui=render_mode == "human", perturbations=p)
        self.gait = BezierGait(cfg.gait)
        self.action_filter = ActionFilter(cfg.gait.action_filter_hz, cfg.control_dt, ACTION_DIM)
        self.imu = Imu(scaled_noise(cfg.noise, p.imu_noise_scale))
        low, high = observation_bounds(
            cfg.contact_sensing,
            cfg.joint_observations,
            cfg.last_action_observation,
            cfg.command_config.ranges if cfg.commands else None,
        )
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._obs_low, self._obs_high = low, high
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._nominal_draw = randomization.nominal_draw(
            self.world.nominal_masses, self.world.foot_links, spec.NOMINAL_BATTERY_VOLTAGE, NOMINAL_FOOT_FRICTION
        )
        self._draw = physics_draw(self._nominal_draw, p)
        self._steps = 0
        # The stress perturbations of what the policy sees and when (spotbench.envs.delays), each
        # built only when on, and their own generator (spotbench.sim.perturbations).
        self._obs_delay = DelayLine(p.observation_delay) if p.observation_delay else None
        self._latency = DelayLine(p.action_latency) if p.action_latency else None
        self._stuck = (
            StuckReadings(p.dropout_probability, p.dropout_steps, _sensor_mask(cfg)) if p.dropout_probability else None
        )
        self._pushes = Pushes(p) if p.push_impulse else None
        self._perturbation_rng = np.random.default_rng()
        # Steering (issue 41): built only with commands on, with its own generator.
        self._commands = CommandSchedule(cfg.command_config, self.gait.limits, cfg.control_dt) if cfg.commands else None
        self._reward_terms = reward_term_names(cfg)

    # --- introspection ----------------------------------------------------------------------
    def physics_params(self) -> dict[str, Any]:
        """This episode's physical parameters: link_masses and foot_friction (PyBullet link index
        -> value, -1 the base), battery_voltage (V), motor_damping (N·m·s/rad)."""
        return self._draw.as_dict()

    @property
    def command(self) -> Command | None:
        """The velocity command in force (vx m/s, vy m/s, wz rad/s), None with commands off."""
        return None if self._commands is None else self._commands.command

    def set_command(self, command: Command | tuple[float, float, float]) -> None:
        """Ask for `command` (vx m/s forward, vy m/s left, wz rad/s counter-clockwise) from the next
        step until the next call or reset, without resampling: what a timed sequence or an operator
        does. The observation shows it from the next step on; the gait approaches it at its
        slew-rate limits. ValueError with commands off or for a bad command."""
        if self._commands is None:
            raise ValueError("this environment takes no command: make it with commands=True")
        command = Command.of(command)
        self._commands.hold(command)
        self.gait.set_command(command)

    # --- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """New episode: new terrain heights and physics draw, robot at rest in the gait's first
        pose. options: `orientation` (base quaternion x y z w) and `position` override the spawn;
        with commands on, `command` (vx, vy, wz) holds one command for the whole episode (else
        they are drawn, CommandConfig). The info has the same keys as a step's, with zero reward
        terms."""
        options = options or {}
        fixed = None
        if "command" in options:
            if self._commands is None:
                raise ValueError("options['command'] needs an environment made with commands=True")
            fixed = Command.of(options["command"])
        super().reset(seed=seed)
        rng, cfg, world = self.np_random, self.config, self.world
        world.terrain.regenerate(rng)
        if cfg.randomize:
            self._draw = randomization.draw(cfg.randomization, rng, world.nominal_masses, world.foot_links)
            self._draw = physics_draw(self._draw, cfg.perturbations)
        world.apply_physics(self._draw)
        self.gait.reset()
        if self._commands is not None:
            self.gait.set_command(self._commands.reset(seed, fixed))
        self.action_filter.reset()
        zero = np.zeros(ACTION_DIM)
        angles = legs_ik(self.gait.foot_targets(zero))
        ground = max(world.terrain.height_at(x, y) for x, y in _STAND_FEET_XY)
        position = np.asarray(
            options.get("position", [0.0, 0.0, ground + spec.STAND_FOOT_HEIGHT + spec.FOOT_RADIUS + 0.003]), dtype=float
        )
        orientation = np.asarray(options.get("orientation", [0.0, 0.0, 0.0, 1.0]), dtype=float)
        world.reset_robot(position, orientation, angles)
        self.imu.reset(rng)
        self._action = zero
        self._steps = 0
        self._state = world.state()
        self._start_x = float(position[0])
        obs = self._observe(self._state, np.zeros(3))
        if seed is not None:
            self._perturbation_rng = np.random.default_rng((PERTURBATION_STREAM, seed))
        for line, first in ((self._obs_delay, obs), (self._stuck, obs), (self._latency, angles)):
            if line is not None:
                line.reset(first)
        if self._pushes is not None:
            self._pushes.reset(self._perturbation_rng)
        metrics = step_metrics(self._state, self._context(self._state, zero, 0.0))
        metrics["action_change_sq"] = metrics["terminated"] = 0.0
        info = _info(dict.fromkeys(self._reward_terms, 0.0), metrics, False, False)
        if self._commands is not None:
            metrics.update(command_metrics(self._state, self._commands.command))
            info["command"] = self._commands.command
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have {ACTION_DIM} values, got shape {np.shape(action)}")
        if not np.isfinite(a).all():
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ValueError(f"action[{bad}] is {a[bad]}: actions must be finite")
        a = self.action_filter(np.clip(a, -1.0, 1.0))
        cfg, world = self.config, self.world
        self.gait.advance(self.dt, a)
        targets = legs_ik(self.gait.foot_targets(a))
        world.command(targets if self._latency is None else self._latency(targets))
        if self._pushes is not None:
            impulse = self._pushes.advance(self.dt)
            if impulse is not None:
                world.push(impulse)
        work = world.step(cfg.substeps)
        self._steps += 1
        previous, state = self._state, world.state()
        self._state = state
        metrics = step_metrics(state, self._context(previous, a, work))
        change = a - self._action
        metrics["action_change_sq"] = sum_of_squares(change)
        self._action = a
        fell = has_fallen(state, metrics, cfg.termination)
        joint_violation = joint_limit_violated(state, cfg.termination)
        terminated = fell or joint_violation
        metrics["terminated"] = float(terminated)
        terms = cfg.reward.terms(metrics)
        command = None
        if self._commands is not None:
            command = self._commands.command
            metrics.update(command_metrics(state, command))
            del terms["forward"]
            terms = {**cfg.command_config.terms(metrics), **terms}
            if self._commands.after_step():  # the next command: in this step's observation
                self.gait.set_command(self._commands.command)
        reward = float(sum(terms.values()))
        truncated = (not terminated) and (self._steps >= cfg.horizon or (command is not None and self._at_edge(state)))
        lin_acc = (state.linear_velocity - previous.linear_velocity) / self.dt
        info = _info(terms, metrics, fell, joint_violation)
        if command is not None:
            info["command"] = command
        return self._perceived(self._observe(state, lin_acc)), reward, terminated, truncated, info

    def _at_edge(self, state: RobotState) -> bool:
        """Whether the body centre is within EDGE_MARGIN of the rough ground's edge (flat: never)."""
        if self.config.terrain.kind == "flat":
            return False
        x_low, x_high, y_half = field_extent(self.config.terrain)
        x, y = float(state.position[0]), float(state.position[1])
        return not (x_low + EDGE_MARGIN < x < x_high - EDGE_MARGIN and abs(y) < y_half - EDGE_MARGIN)

    def _context(self, previous: RobotState, action: np.ndarray, work: float) -> StepContext:
        x, y = float(self._state.position[0]), float(self._state.position[1])
        ground = self.world.terrain.height_at(x, y)
        return StepContext(previous, action, self.dt, self._start_x, ground, work)

    def _observe(self, state: RobotState, lin_acc: np.ndarray) -> np.ndarray:
        """The sensor readings of `state`: IMU (noisy), gait phases, contact switches (noisy),
        joint readings when configured; saturated at the sensors' full scale."""
        cfg, rng = self.config, self.np_random
        parts = [self.imu.read(state.rotation, state.angular_velocity, lin_acc, rng), self.gait.leg_phases]
        if cfg.contact_sensing:
            parts.append(read_contacts(state.foot_contact, cfg.noise.contact_flip, rng))
        if cfg.joint_observations:
            parts += [state.joint_angles, state.joint_speeds]
        if cfg.last_action_observation:
            parts.append(self._action)
        if self._commands is not None:
            parts.append(np.array(self._commands.command))
        obs = np.concatenate(parts).astype(np.float32)
        np.clip(obs, self._obs_low, self._obs_high, out=obs)
        return obs

    def _perceived(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the policy gets it: stuck readings, then the observation delay."""
        if self._stuck is not None:
            obs = self._stuck(obs, self._perturbation_rng)
        return obs if self._obs_delay is None else self._obs_delay(obs)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        pos = self._state.position.tolist() if hasattr(self, "_state") else [0.0, 0.0, 0.0]
        return self.world.render(self.render_mode, pos)

    def close(self) -> None:
        self.world.close()
