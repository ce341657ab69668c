"""Typed configuration of the SpotMicro environment: every choice the paper leaves open, with its
reason, identical for the three algorithms.

Where the paper is silent:
- control rate 50 Hz: the servos take a PWM frame every 20 ms, so the real robot cannot command
  them faster;
- physics 1 kHz, 20 substeps per control step (see PhysicsConfig);
- horizon 500 control steps (10 s), the same for ARS, SAC and PPO (Table 1's ARS episode length
  of 5000 would leave ARS with fewer than seven updates in the 4 M-step budget);
- reward weights: below;
- a 4 Hz first-order low-pass filter on the 14 actions (GaitConfig.action_filter_hz), a deviation
  from the paper's environment, measured in scripts/ablation.py; 0 restores the paper's.

Steering (issue 41, docs/steering.md) is an input like the sensors, off by default: with
`commands` on the environment asks for a body-velocity command (CommandConfig), appends it to the
observation and rewards tracking it instead of eq. 5's forward speed; the paper's four scenarios
and their fingerprint are untouched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from spotbench.errors import UsageError
from spotbench.gait.bezier import GaitConfig
from spotbench.gait.command import COMMAND_NAMES
from spotbench.gait.steer import command_limits
from spotbench.scenarios import is_steering, parse_scenario
from spotbench.sim.config import DEFAULT_ENGINE, ENGINES, PhysicsConfig, TerrainConfig, check_engine
from spotbench.sim.perturbations import PerturbationConfig
from spotbench.sim.randomization import RandomizationConfig
from spotbench.sim.sensors import NoiseConfig


def _term(weight: float, metric: str, sign: float) -> Any:
    """A reward term: weight x sign x the step metric it scales (see spot_env.step_metrics)."""
    return field(default=weight, metadata={"metric": metric, "sign": sign})


@dataclass(frozen=True)
class RewardWeights:
    """Weights of eq. 5 (per control step). Each field is one term of the reward and of
    `info["reward_terms"]`: its metadata names the step metric it scales and the term's sign, so
    adding a term is one line here.

    forward 2.0 makes a good 0.3 m/s walk worth ~0.6 per step. The penalties are sized against
    what the open-loop trot produces on flat ground (`spotbench walk --episodes 10`,
    docs/performance.md#the-open-loop-gait): posture |roll|+|pitch| ~0.06 rad -> 0.06 per step,
    smoothness Sum qdd^2 ~1e5 rad^2/s^4 -> 0.1, slip (contact-point speed summed over stance
    feet) ~0.03 m/s -> 0.016; none outweighs the forward term for that gait (asserted in
    tests/test_env.py). energy 0.01 per unit Sum u^2 costs a saturated action 0.14 per step. The
    fall penalty equals ~40 steps of good walking: large enough that falling never pays.
    """

    forward: float = _term(2.0, "forward_velocity", +1.0)
    posture: float = _term(1.0, "tilt", -1.0)
    smoothness: float = _term(1e-6, "joint_acc_sq", -1.0)
    energy: float = _term(0.01, "action_sq", -1.0)
    slip: float = _term(0.5, "slip_speed", -1.0)
    action_rate: float = _term(0.0, "action_change_sq", -1.0)
    """Not in eq. 5 (0 by default): Sum (a_t - a_(t-1))^2, legged_gym's action-rate penalty."""
    fall: float = _term(20.0, "terminated", -1.0)

    def terms(self, metrics: dict[str, float]) -> dict[str, float]:
        """Each term's value for one step's metrics."""
        return {
            f.name: f.metadata["sign"] * getattr(self, f.name) * metrics[f.metadata["metric"]] for f in fields(self)
        }


REWARD_TERMS: tuple[str, ...] = tuple(f.name for f in fields(RewardWeights))
TRACKING_TERMS: tuple[str, ...] = ("tracking_xy", "tracking_yaw")
"""The velocity-tracking terms that replace eq. 5's forward term when commands are on."""
COMMAND_REWARD_TERMS: tuple[str, ...] = TRACKING_TERMS + tuple(t for t in REWARD_TERMS if t != "forward")
"""info["reward_terms"] with commands on: tracking instead of forward, eq. 5's penalties kept."""
COMMAND_METRICS: tuple[str, ...] = (
    "x", "y", "yaw", "vx", "vy", "wz", "vx_error", "vy_error", "wz_error", "command_vx", "command_vy", "command_wz"
)  # fmt: skip
"""What info["metrics"] gains with commands on: the base's world position x, y (m) and heading yaw
(rad), for paths and drift; the achieved body-frame velocity (vx, vy along the
body's heading in the ground plane, m/s; wz the yaw rate, rad/s), achieved minus commanded, and
the command the step was scored against."""


@dataclass(frozen=True)
class CommandConfig:
    """Which commands a commands-on environment asks for, how often, and how tracking is paid.

    Training ranges, inside what the open-loop gait achieves. benchmarks/command_envelope.py (the
    zero action, commands held all episode, means after 2 s of 10 s episodes, randomized physics,
    4 seeds per command and ground; docs/steering.md has the whole table) measured, commanded ->
    achieved (mean over seeds):
      flat:  vx -0.15 -> -0.155, 0.1 -> 0.087, 0.2 -> 0.188, 0.3 -> 0.314, 0.35 -> 0.354 m/s;
             vy +-0.15 -> +0.151/-0.149 m/s; wz +-0.5 -> +0.47/-0.55, +-1.0 -> +1.04/-1.08 rad/s
      rough: vx -0.15 -> -0.133, 0.1 -> 0.067, 0.2 -> 0.159, 0.3 -> 0.196, 0.35 -> 0.196 m/s;
             vy +-0.15 -> +0.124/-0.127 m/s; wz +-0.5 -> +0.46/-0.42, +-1.0 -> +0.73/-0.86 rad/s
    and no fall in its 240 episodes. So vx in [-0.15, 0.3], vy in [-0.15, 0.15] and wz in
    [-1, 1]: on flat ground the open-loop gait tracks every command of the grid inside them within
    0.02 m/s (vx, vy) and 0.08 rad/s (wz), on rough ground it reaches 62 % (0.05 m/s forward) to
    100 % of them, 0.3 m/s forward at 65 %, without falling; beyond 0.3 m/s forward the rough
    ground gains nothing (0.35 -> 0.196). All inside the gait's kinematic
    limits (spotbench.gait.steer: +-0.37 m/s forward and backward, +-0.30 m/s lateral, +-2.6
    rad/s yaw), so every command asked for is one the gait can be steered to, and the policy's
    job is to track it better, not to invent a gait.

    Resampling every 5 s: two commands per 10 s episode (legged_gym resamples every 10 s of its
    20 s episodes, the same two per episode): each holds 4 s after the gait's slew (under 1 s at
    the slew-rate limits), long enough for tracking to settle and be scored, and every episode
    trains one change of command. None: one command per episode.

    Tracking: w exp(-|v_xy,cmd - v_xy|^2 / sigma_xy) and w exp(-(wz,cmd - wz)^2 / sigma_yaw), as
    legged_gym, whose sigma 0.25 (m/s)^2 suits robots commanded up to 1 m/s, 3 to 5 times
    SpotMicro's ~0.3 m/s: scaled by the squared speed ratio (0.3/1)^2, sigma_xy = 0.0225 (an error
    of 0.15 m/s, half the forward range, earns e^-1 of the weight). Turning rates are not scaled
    by size: the yaw range is legged_gym's own +-1 rad/s, and so is sigma_yaw = 0.25 (an error of
    0.5 rad/s earns e^-1). Both are scored on the true instantaneous velocity, so the trot's own
    sway (per-step RMS 0.04 to 0.12 m/s and 0.3 to 0.56 rad/s at an on-target mean, flat ground)
    costs some reward too: a steadier body earns more. Weights: legged_gym's 2:1 between linear
    and yaw tracking, sized so that perfect tracking earns 0.9 per step against eq. 5's 0.6 for a
    good 0.3 m/s walk: eq. 5's penalties keep about their weight against the task term, and a
    fall (-20) still costs more than 20 steps of perfect tracking.
    """

    vx_range: tuple[float, float] = (-0.15, 0.3)
    """Forward speed (m/s), uniform."""
    vy_range: tuple[float, float] = (-0.15, 0.15)
    """Lateral speed (m/s, + left), uniform."""
    wz_range: tuple[float, float] = (-1.0, 1.0)
    """Yaw rate (rad/s, + counter-clockwise), uniform."""
    resample_interval: float | None = 5.0
    """Seconds between new commands within an episode; None: one command per episode."""
    stand_probability: float = 0.1
    """Chance that a sampled command is zero (stand still)."""
    turn_probability: float = 0.1
    """Chance that a sampled command is a pure turn in place (vx = vy = 0, wz from wz_range)."""
    tracking_xy: float = 0.6
    """Weight of the planar velocity-tracking term (per step)."""
    tracking_yaw: float = 0.3
    """Weight of the yaw-rate tracking term (per step)."""
    sigma_xy: float = 0.0225
    """(m/s)^2: exp(-|error|^2 / sigma_xy)."""
    sigma_yaw: float = 0.25
    """(rad/s)^2: exp(-error^2 / sigma_yaw)."""

    def __post_init__(self) -> None:
        for name in ("vx_range", "vy_range", "wz_range"):
            value = getattr(self, name)
            if len(value) != 2 or not all(math.isfinite(v) for v in value) or value[0] > value[1]:
                raise ValueError(f"command {name} must be (low, high) with finite low <= high, got {value}")
        if self.resample_interval is not None and not (
            math.isfinite(self.resample_interval) and self.resample_interval > 0
        ):
            raise ValueError(
                f"command resample_interval must be positive seconds or None, got {self.resample_interval}"
            )
        p, q = self.stand_probability, self.turn_probability
        if not (0.0 <= p <= 1.0 and 0.0 <= q <= 1.0 and p + q <= 1.0):
            raise ValueError(
                f"command stand_probability and turn_probability must be in [0, 1] with a sum <= 1, got {p} and {q}"
            )
        if q > 0 and self.wz_range == (0.0, 0.0):
            raise ValueError("command turn_probability > 0 needs a yaw range (wz_range is (0, 0))")
        if not (self.sigma_xy > 0 and self.sigma_yaw > 0):
            raise ValueError(f"command sigma_xy and sigma_yaw must be > 0, got {self.sigma_xy}, {self.sigma_yaw}")
        if not (self.tracking_xy >= 0 and self.tracking_yaw >= 0):
            raise ValueError("command tracking weights must be >= 0")

    @property
    def ranges(self) -> tuple[tuple[float, float], ...]:
        """(low, high) of vx, vy, wz: the observation's bounds for the command."""
        return self.vx_range, self.vy_range, self.wz_range

    def terms(self, metrics: dict[str, float]) -> dict[str, float]:
        """The tracking terms for one step's metrics (vx_error, vy_error, wz_error)."""
        xy = metrics["vx_error"] ** 2 + metrics["vy_error"] ** 2
        return {
            "tracking_xy": self.tracking_xy * math.exp(-xy / self.sigma_xy),
            "tracking_yaw": self.tracking_yaw * math.exp(-(metrics["wz_error"] ** 2) / self.sigma_yaw),
        }


@dataclass(frozen=True)
class TerminationConfig:
    """A fall: roll or pitch past max_tilt, the body centre closer than min_height to the ground
    under it, or the body box touching the ground. A joint more than joint_margin past a limit
    also ends the episode."""

    max_tilt: float = 0.7
    min_height: float = 0.09
    joint_margin: float = 0.05


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines the task. `scenario()` builds the paper's four."""

    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    contact_sensing: bool = True
    randomize: bool = True
    joint_observations: bool = False
    """Deviation from Table 1, off by default: append 12 joint angles and 12 joint speeds (as read
    by servos with position feedback) to the paper's 16 values."""
    last_action_observation: bool = False
    """Deviation from Table 1, off by default: append the previous step's 14 action values (after
    clipping). Eq. 5 charges joint acceleration, which the paper's 16 values cannot predict; the
    previous action lets a critic see what a change of action will cost."""
    control_dt: float = 0.02
    horizon: int = 500
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)
    reward: RewardWeights = field(default_factory=RewardWeights)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    engine: str = DEFAULT_ENGINE
    """The physics engine (spotbench.sim.config.ENGINES): "pybullet", the default, or "mujoco".
    The same robot, servo chip, sensors, randomization, terrain, reward and termination in both;
    nothing above spotbench.sim knows which one runs."""
    perturbations: PerturbationConfig = field(default_factory=PerturbationConfig)
    """Stress perturbations beyond the training distribution (spotbench.sim.perturbations), all off
    by default: delays, stuck readings, weak servos, low battery, payload, shifted centre of mass,
    low friction, rougher ground, pushes."""
    commands: bool = False
    """Steering (issue 41), off by default (the paper's task): ask for a body-velocity command
    (command_config), append it to the observation, reward tracking it (CommandConfig)."""
    command_config: CommandConfig = field(default_factory=CommandConfig)
    """Which commands are asked for and how tracking is paid; read only with commands on."""

    def __post_init__(self) -> None:
        check_engine(self.engine)
        ratio = self.control_dt / self.physics.dt
        if self.control_dt <= 0 or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"control_dt={self.control_dt} must be a positive multiple of physics dt={self.physics.dt}"
            )
        if self.horizon < 1:
            raise ValueError(f"horizon must be at least 1 step, got {self.horizon}")
        if self.commands:
            self._check_commands()

    def _check_commands(self) -> None:
        """Training ranges the gait can be steered to, and a resampling interval of whole steps."""
        c, g = self.command_config, self.gait
        limits = command_limits(g.period, g.swing_fraction, g.clearance, tuple(g.residual_range))
        bounds = {
            "vx": (-limits.vx_backward, limits.vx_forward),
            "vy": (-limits.vy, limits.vy),
            "wz": (-limits.wz, limits.wz),
        }
        for name, (low, high) in zip(COMMAND_NAMES, c.ranges):
            lowest, highest = bounds[name]
            if low < lowest - 1e-12 or high > highest + 1e-12:
                raise ValueError(
                    f"command {name}_range ({low:g}, {high:g}) goes beyond what the gait can be steered to "
                    f"({lowest:.3g}, {highest:.3g}; spotbench.gait.steer.command_limits)"
                )
        interval = c.resample_interval
        if interval is not None and interval < self.control_dt:
            raise ValueError(
                f"command resample_interval {interval:g} s is shorter than one control step ({self.control_dt:g} s)"
            )

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.physics.dt))


def scenario(terrain: str = "flat", contact_sensing: bool = True, randomize: bool = True, **overrides) -> EnvConfig:
    """One of the paper's scenarios (flat or rough terrain, with or without contact sensing)."""
    return EnvConfig(
        terrain=TerrainConfig(kind=terrain), contact_sensing=contact_sensing, randomize=randomize, **overrides
    )


def env_config_for(scenario_id: str, horizon: int | None = None, **overrides: Any) -> EnvConfig:
    """The environment every algorithm trains in for a scenario like 'flat-contact' (a '-steer'
    scenario, 'flat-contact-steer', turns commands on); keyword overrides replace EnvConfig fields
    (for ablations: the same for every algorithm compared)."""
    try:
        terrain, sensing = parse_scenario(scenario_id)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if horizon is not None:
        overrides["horizon"] = horizon
    if is_steering(scenario_id):
        overrides.setdefault("commands", True)
    try:
        return scenario(terrain, contact_sensing=sensing == "contact", randomize=True, **overrides)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"bad environment override {overrides}: {exc}") from None


def run_engine(run_config: Any, source: object = "a run's config.json") -> str:
    """The physics engine a run's config.json (its parsed record) says the run was trained in:
    its env.engine, or PyBullet for a run recorded before the env had an engine; a UsageError
    naming `source` for an engine this code does not know."""
    env = run_config.get("env") if isinstance(run_config, dict) else None
    engine = env.get("engine", DEFAULT_ENGINE) if isinstance(env, dict) else DEFAULT_ENGINE
    if engine not in ENGINES:
        raise UsageError(f"{source}: unknown engine {engine!r} (choose one of {', '.join(ENGINES)})")
    return str(engine)


def reward_term_names(config: EnvConfig) -> tuple[str, ...]:
    """The keys of info["reward_terms"] in an environment of `config`: eq. 5's, or with commands
    on the tracking terms in place of forward."""
    return COMMAND_REWARD_TERMS if config.commands else REWARD_TERMS
