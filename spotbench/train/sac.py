"""SAC whose actor waits for its critic and is kept smooth.

SAC starts here from the open-loop gait (the actor's mean near zero), like ARS and PPO. Three
things then went wrong on this task (scripts/ablation.py and scripts/sac_diagnostics.py measured
them; docs/ablation.md has the tables):

- From its first gradient step the actor follows the action-gradient of a critic that has seen
  almost no data; within a few thousand steps that walks the deterministic policy away from the
  gait (return -238 after 8 k steps against the gait's +247). Holding the actor (and the entropy
  coefficient) still for the first `actor_delay` gradient steps lets the critic learn the gait's
  neighbourhood first.
- The deterministic policy SAC then learns jitters: its actions change by 0.20 a step for a mean
  |a| of 0.20, with ideal sensors as with noisy ones (so it is a closed-loop oscillation, not
  sensor noise passed on), and an extra low-pass on its output alone takes it from 157 to 49
  below the gait. The critic cannot charge that jitter to the action (the observation holds
  neither the previous action nor the servo state), so nothing in SAC's loss discourages it.
  CAPS (Mysore et al. 2021, "Regularizing action policies for smooth control with reinforcement
  learning") adds the missing term to the actor: a temporal penalty on the change of the
  deterministic action between consecutive states, and a spatial one between a state and a
  perturbed copy.

- With both, the deterministic policy stopped jittering (0.02 a step) but still drifted away
  from the gait (mean |a| 0.20, 120 below it at 40 k steps): the critic's action-gradient
  carried no usable signal (a constant offset along its mean direction at the gait changed the
  return by +9, against it by +15, 2 SE 44 and 22). The likely reason, and the fix that worked: an
  action reaches the servos through the 4 Hz action filter and the servos' lag, neither of which
  the observation shows, so its effect lies in rewards a next-state value cannot attribute to it.
  SB3's n-step replay (SACParams.n_steps = 5, 100 ms) puts those rewards in the target, and SAC
  then learns (40 above the gait at 40 k steps).

The critic and entropy updates are SB3's; the smoothness terms take one more actor gradient
step on their own batch after each of SB3's (alternating steps on the two losses). `update`
chooses who computes them: "sb3" runs SB3's own `SAC.train` in float32, "lean" the same steps
written for the CPU in spotbench.train.sac_update, with the hidden layers' products in
`precision` (SACParams says why and what it measured).
"""

from __future__ import annotations

import warnings
from typing import Any

import torch
from stable_baselines3 import SAC

from spotbench.train.precision import PRECISION_DTYPES
from spotbench.train.sac_update import Caps, caps_batch, train_lean

UPDATES = ("sb3", "lean")


class SmoothSAC(SAC):
    """SB3's SAC with (0) the actor's own learning rate `actor_learning_rate` (None: SB3's one
    rate for all), (1) the actor's and entropy coefficient's learning rates at 0 for the first
    `actor_delay` gradient steps and (2) CAPS smoothness steps on the actor, weights
    `temporal_smoothness` and `spatial_smoothness` (0, 0: none), perturbation `spatial_sigma` in
    the units of the (normalized) observation, (3) its steps computed by `update` ("sb3" or
    "lean") with the lean update's hidden layers in `precision` ("float32" or "bfloat16")."""

    def __init__(
        self,
        *args: Any,
        actor_delay: int = 0,
        actor_learning_rate: float | None = None,
        temporal_smoothness: float = 0.0,
        spatial_smoothness: float = 0.0,
        spatial_sigma: float = 0.1,
        update: str = "sb3",
        precision: str = "float32",
        **kwargs: Any,
    ) -> None:
        if update not in UPDATES or precision not in PRECISION_DTYPES:
            choices = f"{UPDATES}, {tuple(PRECISION_DTYPES)}"
            raise ValueError(f"update {update!r}, precision {precision!r}: choose from {choices}")
        if update == "sb3" and precision != "float32":
            raise ValueError("SB3's own update runs in float32 only; reduced precision needs update='lean'")
        self.update, self.precision = update, precision
        self.actor_delay = actor_delay
        self.actor_learning_rate = actor_learning_rate
        self.temporal_smoothness = temporal_smoothness
        self.spatial_smoothness = spatial_smoothness
        self.spatial_sigma = spatial_sigma
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)
        if self.actor_learning_rate is not None:
            for group in self.actor.optimizer.param_groups:
                group["lr"] = self.actor_learning_rate
        if self._n_updates < self.actor_delay:
            frozen = [self.actor.optimizer] + ([self.ent_coef_optimizer] if self.ent_coef_optimizer is not None else [])
            for optimizer in frozen:
                for group in optimizer.param_groups:
                    group["lr"] = 0.0

    def _setup_model(self) -> None:
        with warnings.catch_warnings():
            # A loaded model names its n-step buffer class, whose saved kwargs carry n_steps; SB3
            # then warns that n_steps "is ignored", which is not so.
            warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored")
            super()._setup_model()

    def _mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action (tanh of the Gaussian's mean) for a batch of observations."""
        mean, _, _ = self.actor.get_action_dist_params(obs)
        return torch.tanh(mean)

    def smoothness_loss(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """CAPS: weighted mean squared distances between the deterministic actions of consecutive
        states and of a state and its perturbed copy (summed over the action's values)."""
        action = self._mean_action(obs)
        loss = torch.zeros((), device=obs.device)
        if self.temporal_smoothness > 0:
            loss = loss + self.temporal_smoothness * (action - self._mean_action(next_obs)).pow(2).sum(1).mean()
        if self.spatial_smoothness > 0:
            near = obs + self.spatial_sigma * torch.randn_like(obs)
            loss = loss + self.spatial_smoothness * (action - self._mean_action(near)).pow(2).sum(1).mean()
        return loss

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        if self.update == "lean":
            self._train_lean(gradient_steps, batch_size)
            return
        super().train(gradient_steps, batch_size)
        if self.temporal_smoothness <= 0 and self.spatial_smoothness <= 0:
            return
        losses = []
        for _ in range(gradient_steps):
            loss = self.smoothness_loss(*caps_batch(self, batch_size))
            self.actor.optimizer.zero_grad()
            loss.backward()
            self.actor.optimizer.step()
            losses.append(loss.item())
        self.logger.record("train/smoothness_loss", sum(losses) / len(losses))

    def _train_lean(self, gradient_steps: int, batch_size: int) -> None:
        """SB3's bookkeeping around spotbench.train.sac_update's steps."""
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        self._update_learning_rate(optimizers + ([self.ent_coef_optimizer] if self.ent_coef_optimizer else []))
        with torch.no_grad():
            caps = Caps(self.temporal_smoothness, self.spatial_smoothness, self.spatial_sigma)
            logs = train_lean(self, caps, gradient_steps, batch_size, PRECISION_DTYPES[self.precision])
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for name, value in logs.items():
            self.logger.record(f"train/{name}", value)
