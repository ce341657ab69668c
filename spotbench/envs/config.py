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
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from spotbench.errors import UsageError
from spotbench.gait.bezier import GaitConfig
from spotbench.scenarios import parse_scenario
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
    what the open-loop trot produces on flat ground (`spotbench walk --episodes 10`, README):
    posture |roll|+|pitch| ~0.06 rad -> 0.06 per step, smoothness Sum qdd^2 ~1e5 rad^2/s^4 ->
    0.1, slip (contact-point speed summed over stance feet) ~0.03 m/s -> 0.016; none outweighs
    the forward term for that gait (asserted in tests/test_env.py). energy 0.01 per unit Sum u^2
    costs a saturated action 0.14 per step. The fall penalty equals ~40 steps of good walking:
    large enough that falling never pays.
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

    def __post_init__(self) -> None:
        check_engine(self.engine)
        ratio = self.control_dt / self.physics.dt
        if self.control_dt <= 0 or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"control_dt={self.control_dt} must be a positive multiple of physics dt={self.physics.dt}"
            )
        if self.horizon < 1:
            raise ValueError(f"horizon must be at least 1 step, got {self.horizon}")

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
    """The environment every algorithm trains in for a scenario like 'flat-contact'; keyword
    overrides replace EnvConfig fields (for ablations: the same for every algorithm compared)."""
    try:
        terrain, sensing = parse_scenario(scenario_id)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if horizon is not None:
        overrides["horizon"] = horizon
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
