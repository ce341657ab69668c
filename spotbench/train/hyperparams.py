"""Table 1 of the paper, the one place that holds the algorithms' hyperparameters.

Where Table 1 cannot be followed as written, the deviation is stated here:

- ARS episode length 5000: all three algorithms share the environment's horizon of 500 control
  steps (10 s, `EnvConfig.horizon`). At 5000 steps an ARS update (64 directions x 2 rollouts)
  would cost 640 k steps, leaving ARS 6 updates in the 4 M-step budget; identical conditions also
  require one horizon for all.
- ARS "evaluation every 10 iterations": every algorithm is evaluated every E environment steps
  instead (the same E for all), so the learning curves share one x axis.
- ARS "reward normalization": ARS v2's division of the step by the standard deviation of the
  collected returns (sigma_R in eq. 2), which sb3-contrib's ARS does; "observation normalization"
  is a running mean/std filter (VecNormalize, observations only).
- Observation normalization (the running mean/std filter) for SAC and PPO too: Table 1 lists it
  for ARS only, but identical conditions mean identical inputs. Reward normalization stays ARS's
  alone (PPO's `normalize_rewards` option exists; scripts/ablation.py measured it: no gain).
- SAC's update differs from SB3's in three stated ways (SACParams: actor_delay, n_steps and the
  CAPS smoothness terms), each with the measurement behind it; together they make SAC learn here.
- SAC's update ratio is not in Table 1: one gradient step per environment step (SB3's default,
  and the original SAC's), learning from the first 1000 steps of random actions.
- SAC's and PPO's initial action standard deviation is not in Table 1: 0.2 for both instead of
  SB3's ~1.0 (see PPOParams.initial_action_std for the measurement behind it). SAC's mean head
  starts scaled by 0.01, as SB3 already does for PPO's, so that all three algorithms start at the
  open-loop gait (ARS from its zero policy).
- ARS never exceeds the step budget: it runs only updates whose worst case fits in what is left.
- PPO's rollout length 2048 is the total over parallel workers: each of K workers collects
  2048 / K steps, so an update sees the same amount of data whatever K is.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

PAPER_TOTAL_STEPS = 4_000_000
ALGORITHMS = ("ars", "sac", "ppo")


@dataclass(frozen=True)
class ARSParams:
    """Table 1 (I): linear policy, alpha 0.02, nu 0.02, 64 directions, top 32."""

    n_delta: int = 64
    n_top: int = 32
    learning_rate: float = 0.02
    delta_std: float = 0.02
    normalize_observations: bool = True
    zero_policy: bool = True


@dataclass(frozen=True)
class SACParams:
    """Table 1 (II): 2x256 actor-critic, lr 3e-4, initial entropy coefficient 0.1 (log 0.1 in
    the table: the log of the coefficient), gamma 0.99, tau 0.01, 1 M buffer, batch 256."""

    net_arch: tuple[int, ...] = (256, 256)
    learning_rate: float = 3e-4
    initial_entropy_coefficient: float = 0.1
    gamma: float = 0.99
    tau: float = 0.01
    buffer_size: int = 1_000_000
    batch_size: int = 256
    checkpoint_every: int = 8192
    normalize_observations: bool = True
    """Not in Table 1 for SAC: the same observation filter as ARS, so all three see the same inputs."""
    learning_starts: int = 1000
    gradient_steps: int = 1
    actor_delay: int = 10_000
    """Not in Table 1: gradient steps for which only the critic learns (spotbench.train.sac).
    scripts/ablation.py, 40 k steps, 12 held-out seeds, action filter on: plain SAC ends 438 below
    the open-loop gait (its deterministic actions jump by 0.40 a step), with the actor held for
    the first 10 k steps 154 below. Neither learns alone; this one collapses less."""
    n_steps: int = 5
    """Not in Table 1: the critic's target sums 5 rewards before it bootstraps (SB3's n-step
    replay; 1 is SAC's one-step target). An action reaches the servos through the 4 Hz filter
    (time constant 2 steps) and the servos' lag, and the observation shows neither, so a one-step
    target leaves the action's effect to a next-state value that cannot see it. 5 steps (100 ms)
    span both lags. Measured with the other changes here, 40 k steps: 1 step ends 120 below the
    gait, 5 steps 40 above it (2 SE 20.5), the first SAC here that learns."""
    actor_learning_rate: float | None = None
    """Not in Table 1 (which gives one rate for both): the actor's own rate; None (the default)
    uses learning_rate. An option for the ablation: a 10x slower actor (3e-5) delayed the decline
    of one-step SAC with CAPS but did not stop it (return 204, then 179 against 236 at 20 k and 40 k)."""
    temporal_smoothness: float = 10.0
    """Not in Table 1: CAPS's weight on the squared change of the deterministic action between
    consecutive states (spotbench.train.sac). Without it SAC's deterministic actions jump by 0.20 a
    step, a closed-loop oscillation the critic cannot see; with weights 10 by 0.02 to 0.04 (weight 1
    collapsed by 24 k steps)."""
    spatial_smoothness: float = 10.0
    """Not in Table 1: CAPS's weight on the squared change of the deterministic action under a
    perturbation of the observation of std spatial_sigma (normalized units)."""
    spatial_sigma: float = 0.1
    """The spatial term's perturbation: 0.1 standard deviations of each observation value."""
    train_freq: int = 1
    """Env steps between update phases; with gradient_steps the same, one update per env step."""
    target_entropy_per_action: float = -1.0
    """Not in Table 1: SB3's (and the original SAC's) target, -1 nat per action value, i.e. -14,
    holds each action's pre-tanh std near 0.09."""
    update: str = "lean"
    """Not in Table 1 (how, not what): "lean" computes SAC's and CAPS's steps with hand-written
    gradients and stacked networks (spotbench.train.sac_update), "sb3" with SB3's own
    `SAC.train` and autograd, today's exact float32 update. The same mathematics: in float32
    the two agree to float rounding (tests/test_sac_update.py). Measured side by side on one core
    by benchmarks/sac_speed.py (docs/performance.md#sacs-speed); with bfloat16 the lean update is what makes
    the study's SAC at least as fast as plain SB3 SAC despite CAPS's extra actor step."""
    precision: str = "auto"
    """Not in Table 1: the precision of the 256x256 products in the lean update: "bfloat16" where
    the CPU has AMX or AVX-512 BF16 (spotbench.train.precision; "auto" resolves it, and a run's
    config.json records the result), else "float32". Master weights, Adam, heads, targets and
    losses stay float32. Measured with the other changes, 40 k steps, the ablation's 12 held-out
    seeds (docs/ablation.md): bfloat16 +33.4 above the open-loop gait (2 SE 18.9), today's exact
    float32 SB3 update +40.0 (2 SE 20.5): within each other's intervals; step change 0.033
    against 0.035."""
    initial_action_std: float = 0.2
    """Not in Table 1: the actor's initial std before tanh (SB3 starts near 1.0, which drowns the
    gait as it does for PPO). Set through the log-std head's bias, so SAC starts from the same
    exploration scale as PPO; entropy tuning (target -14) takes it from there."""


@dataclass(frozen=True)
class PPOParams:
    """Table 1 (III): 2x256 actor-critic, rollout 2048, 10 epochs, minibatch 256, gamma 0.99,
    lambda 0.95, clip 0.2, lr 3e-4, Adam."""

    net_arch: tuple[int, ...] = (256, 256)
    rollout_length: int = 2048
    n_epochs: int = 10
    batch_size: int = 256
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    learning_rate: float = 3e-4
    normalize_observations: bool = True
    """Not in Table 1 for PPO: the same observation filter as ARS, so all three see the same inputs."""
    normalize_rewards: bool = False
    """Not in Table 1 for PPO: VecNormalize's return-scale reward normalization (RL Zoo's
    `normalize: true` for PyBullet tasks)."""
    initial_action_std: float = 0.2
    """Not in Table 1. SB3's default, 1.0, drowns the gait: actions drawn with std 1 give returns of
    -500 to -1300 against +100 for the open-loop gait (smoothness and posture penalties), and after
    80 k steps the policy's std was still 0.95 and its deterministic return -360. 0.2 is the scale
    of a useful residual, about that of SAC's and ARS's early exploration."""


TABLE1: dict[str, ARSParams | SACParams | PPOParams] = {"ars": ARSParams(), "sac": SACParams(), "ppo": PPOParams()}


def params_for(algo: str, overrides: dict[str, Any] | None = None) -> ARSParams | SACParams | PPOParams:
    """Table 1's parameters for `algo`, with named fields replaced (e.g. a small test budget)."""
    from spotbench.errors import UsageError

    if algo not in TABLE1:
        raise UsageError(f"unknown algorithm {algo!r}: choose one of {', '.join(ALGORITHMS)}")
    base = TABLE1[algo]
    overrides = dict(overrides or {})
    unknown = set(overrides) - set(asdict(base))
    if unknown:
        raise UsageError(f"unknown {algo} hyperparameter(s) {sorted(unknown)}: known are {sorted(asdict(base))}")
    if "net_arch" in overrides:
        overrides["net_arch"] = tuple(overrides["net_arch"])
    return replace(base, **overrides)
