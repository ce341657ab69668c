"""SAC whose actor waits for its critic.

SAC starts here from the open-loop gait (the actor's mean near zero), like ARS and PPO. But from
its first gradient step the actor follows the action-gradient of a critic that has seen almost
no data; within a few thousand steps that walks the deterministic policy away from the gait
(scripts/ablation.py: return -238 after 8 k steps against the gait's +247) and the data it then
collects are of falls. Holding the actor (and the entropy coefficient) still for the first
`actor_delay` gradient steps lets the critic learn the gait's neighbourhood first; the update
rule itself is SB3's.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3 import SAC


class DelayedActorSAC(SAC):
    """SB3's SAC with the actor's and entropy coefficient's learning rates at 0 for the first
    `actor_delay` gradient steps (0: plain SAC)."""

    def __init__(self, *args: Any, actor_delay: int = 0, **kwargs: Any) -> None:
        self.actor_delay = actor_delay
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)
        if self._n_updates < self.actor_delay:
            frozen = [self.actor.optimizer] + ([self.ent_coef_optimizer] if self.ent_coef_optimizer is not None else [])
            for optimizer in frozen:
                for group in optimizer.param_groups:
                    group["lr"] = 0.0
