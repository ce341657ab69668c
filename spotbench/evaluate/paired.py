"""Does a policy beat the open-loop gait? The project's one meaning of "learns" (DESIGN.md):
the final deterministic policy's return exceeds the open-loop gait's, paired on held-out seeds
(same terrain, physics draw and sensor noise per seed), by more than twice the standard error of
the paired difference. Also what the policy does with its actions, which is where the failures
of SAC and PPO on this task showed (actions drifting to the bounds, jitter)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from spotbench.envs.rollout import Policy, evaluate_policy, open_loop_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.pairing import paired_difference


@dataclass(frozen=True)
class PairedResult:
    episodes: int
    open_loop_return: float
    policy_return: float
    gain: float
    """Mean over seeds of policy return minus open-loop return."""
    gain_se: float
    """Standard error of that mean (sample std / sqrt(n))."""
    policy_falls: int
    mean_abs_action: float
    action_at_bounds: float
    """Fraction of action values with |a| > 0.99."""
    action_change: float
    """Mean |a_t - a_(t-1)| per value: jitter."""

    @property
    def learned(self) -> bool:
        return self.gain > 2.0 * self.gain_se

    def as_dict(self) -> dict:
        return {**asdict(self), "learned": self.learned}


def open_loop_returns(env: SpotMicroEnv, seeds: list[int]) -> np.ndarray:
    """The open-loop gait's episode returns on `seeds`."""
    return np.array([m.episode_return for m in evaluate_policy(env, open_loop_policy(), seeds)])


def paired_comparison(
    env: SpotMicroEnv, policy: Policy, seeds: list[int], baseline: np.ndarray | None = None
) -> PairedResult:
    """Evaluate `policy` on `seeds` and compare it with the open-loop gait on the same seeds."""
    base = open_loop_returns(env, seeds) if baseline is None else np.asarray(baseline, dtype=float)
    actions: list[np.ndarray] = []

    def recorded(obs: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(policy(obs), dtype=float), -1.0, 1.0)
        actions.append(a)
        return a

    episodes = evaluate_policy(env, recorded, seeds)
    returns = np.array([m.episode_return for m in episodes])
    gain, gain_se = paired_difference(returns, base)
    a = np.array(actions)
    change = float(np.abs(np.diff(a, axis=0)).mean()) if len(a) > 1 else 0.0
    return PairedResult(
        episodes=len(seeds),
        open_loop_return=float(base.mean()),
        policy_return=float(returns.mean()),
        gain=gain,
        gain_se=gain_se,
        policy_falls=int(sum(m.fall for m in episodes)),
        mean_abs_action=float(np.abs(a).mean()),
        action_at_bounds=float((np.abs(a) > 0.99).mean()),
        action_change=change,
    )
