"""SmoothSAC's gradient steps written for the CPU: SB3's SAC update and the CAPS step, the same
mathematics in the same order with the same random draws, with hand-written gradients and the
256x256 products in bfloat16 where the CPU multiplies bfloat16 natively (AMX, AVX-512 BF16).

Why not SB3's own `SAC.train`. At batch 256 and 2x256 networks an update is a few hundred small
tensor operations, and on a CPU each costs several microseconds of dispatch and autograd
bookkeeping whatever its size: measured here, SB3's update with CAPS ran at about 60 a second,
of which the matrix products were a third. Reduced precision alone (torch.autocast) gains
little, since it adds casts to that count and rounds the Q heads and the losses too. So this
module computes the same gradients by hand, with fewer and larger operations:

- Both critics (and both target critics) run as one stacked network: one product for their first
  layers, batched products (bmm) for the rest.
- The actor runs once on observations and next observations together (the target's actions),
  and once on the CAPS batch's states, next states and perturbed states together.
- Backward passes compute only what is used: the actor's loss runs back through the critics to
  the action alone (SB3 also computes the critics' weight gradients there and discards them).
- The 256x256 products, forward and backward, run in `dtype`; first layers and heads, whose
  products are small (a bfloat16 product has a fixed cost of ~25 us here, as much as a small
  float32 one), stay float32, as do master weights, Adam's state, targets, log-probabilities and
  losses. With dtype float32 the update is SB3's to float rounding: tests/test_sac_update.py
  runs both from the same state and random draws and compares the parameters.
- Adam is SB3's optimizer with its fused kernel (one call per network instead of a loop).

The replay buffer (SB3's n-step buffer and the observation filter), the optimizers, the
learning-rate schedule and the saved model stay SB3's: a run saves, resumes and exports as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from torch import Tensor, nn

from spotbench.train.precision import emulated_bfloat16

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
"""SB3's clamp of the actor's log-std (stable_baselines3.sac.policies)."""
SQUASH_EPSILON = 1e-6
"""SB3's epsilon in the tanh correction of the log-probability."""
REDUCED_MIN_WIDTH = 128
"""Products whose matrices are all at least this wide run in the reduced precision: the 256x256
layers (50 us in bfloat16 against 210 us in float32 here); narrower ones stay float32."""
_HALF_LOG_2PI = 0.5 * float(np.log(2.0 * np.pi))


def _linears(module: nn.Module, what: str) -> list[nn.Linear]:
    """The Linear layers of an SB3 MLP, which must alternate with ReLU (SB3's SAC default)."""
    layers = list(module)  # type: ignore[call-overload]
    others = [m for m in layers if not isinstance(m, nn.Linear)]
    if not all(isinstance(m, nn.ReLU) for m in others):
        raise ValueError(f"the lean SAC update needs ReLU activations in the {what}, got {others}")
    return [m for m in layers if isinstance(m, nn.Linear)]


@dataclass
class _Cache:
    """What a stacked forward pass keeps for its backward pass."""

    x: Tensor
    outputs: list[Tensor]
    """Each ReLU's output (K, B, width), float32: where it is positive, gradients pass."""
    inputs: list[Tensor]
    """The same as each later layer's input, in the precision of that layer's product."""

    def head(self, rows: int) -> _Cache:
        """The cache of the first `rows` samples only: a backward pass over the rest would be
        multiplied by zero gradients."""
        return _Cache(self.x[:rows], [h[:, :rows] for h in self.outputs], [h[:, :rows] for h in self.inputs])


Grads = list[tuple[Tensor, Tensor]]
"""Per layer, the stacked weight and bias gradients: (K, out, in) and (K, out)."""


class Caps(NamedTuple):
    """SmoothSAC's CAPS terms (spotbench.train.sac): the weights of the temporal and spatial
    penalties and the spatial perturbation's scale."""

    temporal: float
    spatial: float
    sigma: float


def _mm(a: Tensor, b: Tensor) -> Tensor:
    """Batched product of (K, n, m) by (K, m, p); for K = 1 a plain product, which oneDNN runs
    faster than a batch of one."""
    return torch.mm(a[0], b[0]).unsqueeze(0) if a.shape[0] == 1 else torch.bmm(a, b)


def bfloat16_in_float32(a: Tensor, b: Tensor) -> Tensor:
    """The bfloat16 product of bfloat16 `a` and `b` as a native one is defined (bfloat16 operands,
    float32 products and sums, the result rounded to bfloat16), computed with float32 arithmetic:
    the same numbers up to the order of the sums, at float32's speed where PyTorch's emulation of
    bfloat16 runs 40 times slower (spotbench.train.precision)."""
    return _mm(a.float(), b.float()).to(torch.bfloat16)


def _bmm(a: Tensor, b: Tensor) -> Tensor:
    """_mm, with bfloat16 products computed by bfloat16_in_float32 where the CPU would emulate them."""
    if a.dtype == torch.bfloat16 and a.device.type == "cpu" and emulated_bfloat16():
        return bfloat16_in_float32(a, b)
    return _mm(a, b)


def _relu_grad(grad: Tensor, output: Tensor) -> Tensor:
    """The gradient through a ReLU from its output. (aten's own kernel: building a boolean mask
    and multiplying by it costs ten times as much on this CPU.)"""
    return torch.ops.aten.threshold_backward(grad, output, 0.0)


class StackedMLP:
    """K ReLU MLPs of one shape on one input (the actor: K = 1; the twin critics: K = 2), each
    layer stacked along a leading K axis so that it is one product for all K networks.

    `layers` holds, per layer, the K networks' (weight, bias) pairs, read once: build the stack
    again after an optimizer step."""

    def __init__(self, layers: Sequence[Sequence[tuple[Tensor, Tensor]]], dtype: torch.dtype) -> None:
        self.dtype = dtype
        self.k = len(layers[0])
        with torch.no_grad():  # each weight cast to its product's precision, then stacked
            self.ws = [torch.stack([w.to(self._low(w)) for w, _ in layer]) for layer in layers]
            self.bs = [torch.stack([b for _, b in layer]).unsqueeze(1) for layer in layers]

    def _low(self, w: Tensor) -> torch.dtype:
        return self.dtype if min(w.shape[-2:]) >= REDUCED_MIN_WIDTH else torch.float32

    def forward(self, x: Tensor) -> tuple[Tensor, _Cache]:
        """Outputs (K, B, out) of the K networks on x (B, in), float32, and the backward cache."""
        h = x.expand(self.k, *x.shape)
        cache = _Cache(x, [], [])
        last = len(self.ws) - 1
        for i, (w, b) in enumerate(zip(self.ws, self.bs)):
            h_low = h.to(w.dtype)
            out = _bmm(h_low, w.transpose(1, 2)).float() + b
            if i > 0:
                cache.outputs.append(h)
                cache.inputs.append(h_low)
            h = out if i == last else torch.relu(out)
        return h, cache

    def backward(
        self, grad: Tensor, cache: _Cache, weights: bool = True, inputs: slice | None = None
    ) -> tuple[Grads, Tensor | None]:
        """From d loss / d output (K, B, out): each layer's weight and bias gradients (empty
        unless `weights`), and d loss / d x[:, inputs] summed over the K networks (None unless
        `inputs` names the columns wanted)."""
        grads: Grads = []
        g = grad
        for i in reversed(range(len(self.ws))):
            w = self.ws[i]
            h_in = cache.inputs[i - 1] if i > 0 else cache.x.expand(self.k, *cache.x.shape)
            g_low = g.to(w.dtype)
            if weights:
                grads.append((_bmm(g_low.transpose(1, 2), h_in).float(), g.sum(1)))
            if i > 0:
                g = _relu_grad(_bmm(g_low, w).float(), cache.outputs[i - 1])  # this layer, its input's ReLU
        g_x = _bmm(g, self.ws[0][:, :, inputs]).sum(0) if inputs is not None else None
        return grads[::-1], g_x


def _params(linears: Sequence[nn.Linear]) -> list[tuple[Tensor, Tensor]]:
    return [(m.weight, m.bias) for m in linears]


def _set_grads(nets: Sequence[Sequence[nn.Linear]], grads: Grads) -> None:
    """Stacked gradients into the K networks' .grad (views, no copies)."""
    for k, linears in enumerate(nets):
        for layer, (g_w, g_b) in zip(linears, grads):
            layer.weight.grad, layer.bias.grad = g_w[k], g_b[k]


class Actor:
    """SB3's squashed-Gaussian actor (latent MLP, mean head, log-std head) as one stacked MLP
    whose last layer is both heads side by side."""

    def __init__(self, model: SAC, dtype: torch.dtype) -> None:
        actor = model.actor
        if model.use_sde or not isinstance(actor.mu, nn.Linear):
            raise ValueError("the lean SAC update supports SB3's plain Gaussian actor only (no gSDE, no clipped mean)")
        self.latent = _linears(actor.latent_pi, "actor")
        self.mu, self.log_std = actor.mu, actor.log_std
        self.n = self.mu.out_features
        heads = (torch.cat([self.mu.weight, self.log_std.weight]), torch.cat([self.mu.bias, self.log_std.bias]))
        self.net = StackedMLP([[p] for p in _params(self.latent)] + [[heads]], dtype)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor, Tensor, _Cache]:
        """Mean, clamped log-std, the unclamped log-std (for the clamp's gradient), and the cache."""
        out, cache = self.net.forward(obs)
        mean, raw = out[0, :, : self.n], out[0, :, self.n :]
        return mean, raw.clamp(LOG_STD_MIN, LOG_STD_MAX), raw, cache

    def backward(self, g_mean: Tensor, g_log_std: Tensor | None, cache: _Cache) -> None:
        """Weight gradients into .grad from d loss / d mean and d loss / d log-std (None: zero),
        for the first len(g_mean) samples of the forward pass."""
        g_std = torch.zeros_like(g_mean) if g_log_std is None else g_log_std
        grads, _ = self.net.backward(torch.cat([g_mean, g_std], dim=1).unsqueeze(0), cache.head(len(g_mean)))
        _set_grads([self.latent], grads[:-1])
        g_w, g_b = grads[-1]
        self.mu.weight.grad, self.mu.bias.grad = g_w[0, : self.n], g_b[0, : self.n]
        # No log-std term: no gradient at all (None, as autograd leaves it), so that Adam leaves
        # the head alone instead of stepping it on its momentum.
        if g_log_std is None:
            self.log_std.weight.grad = self.log_std.bias.grad = None
        else:
            self.log_std.weight.grad, self.log_std.bias.grad = g_w[0, self.n :], g_b[0, self.n :]


@dataclass
class Squashed:
    """A tanh-Gaussian sample: u = mean + std * noise, action = tanh(u), and SB3's log-probability
    (its Normal part is -noise^2/2 - log_std - log(2 pi)/2 per value, since u - mean = std * noise)."""

    noise: Tensor
    std: Tensor
    action: Tensor
    log_prob: Tensor
    """(B, 1)"""

    @classmethod
    def draw(cls, mean: Tensor, log_std: Tensor) -> Squashed:
        noise = torch.empty_like(mean).normal_()  # as torch.distributions.Normal.rsample draws it
        std = log_std.exp()
        action = torch.tanh(mean + std * noise)
        normal = (-0.5 * noise.pow(2) - log_std - _HALF_LOG_2PI).sum(1)
        log_prob = normal - torch.log(1 - action.pow(2) + SQUASH_EPSILON).sum(1)
        return cls(noise, std, action, log_prob.unsqueeze(1))

    def grads(self, g_action: Tensor, g_log_prob: Tensor) -> tuple[Tensor, Tensor]:
        """d loss / d mean and d loss / d log-std from d loss / d action (B, n) and
        d loss / d log-probability (B, 1)."""
        a = self.action
        g_u = (g_action + g_log_prob * 2 * a / (1 - a.pow(2) + SQUASH_EPSILON)) * (1 - a.pow(2))
        return g_u, g_u * self.std * self.noise - g_log_prob


class Critics:
    """SB3's twin critics (or their targets) as one stacked MLP on [observation, action]."""

    def __init__(self, model: SAC, target: bool, dtype: torch.dtype) -> None:
        critic = model.critic_target if target else model.critic
        self.nets = [_linears(q, "critic") for q in critic.q_networks]
        self.net = StackedMLP([list(layer) for layer in zip(*(_params(n) for n in self.nets))], dtype)

    def forward(self, obs: Tensor, action: Tensor) -> tuple[Tensor, _Cache]:
        """Q values (K, B, 1)."""
        return self.net.forward(torch.cat([obs, action], dim=1))

    def backward_weights(self, grad: Tensor, cache: _Cache) -> None:
        grads, _ = self.net.backward(grad, cache)
        _set_grads(self.nets, grads)

    def action_grad(self, grad: Tensor, cache: _Cache, obs_dim: int) -> Tensor:
        """d loss / d action from d loss / d Q (K, B, 1), the critics held constant."""
        _, g_action = self.net.backward(grad, cache, weights=False, inputs=slice(obs_dim, None))
        assert g_action is not None
        return g_action


def _clamp_mask(raw: Tensor) -> Tensor:
    """torch.clamp's gradient: 1 inside [min, max], 0 outside."""
    return ((raw >= LOG_STD_MIN) & (raw <= LOG_STD_MAX)).to(raw.dtype)


def sac_step(model: SAC, data, dtype: torch.dtype) -> dict[str, Tensor]:  # noqa: ANN001 (SB3 samples)
    """One SB3 SAC gradient step on a replay batch: entropy coefficient, critics, actor, in SB3's
    order with its random draws. Returns the losses (tensors; nothing here waits on .item())."""
    assert model.log_ent_coef is not None and model.ent_coef_optimizer is not None
    assert isinstance(model.target_entropy, float)
    obs, next_obs = data.observations, data.next_observations
    batch = obs.shape[0]
    actor = Actor(model, dtype)
    both = torch.cat([obs, next_obs])
    mean, log_std, raw, cache = actor.forward(both)
    pi = Squashed.draw(mean[:batch], log_std[:batch])
    nxt = Squashed.draw(mean[batch:], log_std[batch:])

    ent_coef = model.log_ent_coef.detach().exp()
    ent_coef_loss = -(model.log_ent_coef.detach() * (pi.log_prob + model.target_entropy)).mean()
    model.log_ent_coef.grad = -(pi.log_prob + model.target_entropy).mean().reshape(1)
    model.ent_coef_optimizer.step()

    discounts = data.discounts if data.discounts is not None else model.gamma
    next_q = Critics(model, True, dtype).forward(next_obs, nxt.action)[0].min(0).values
    target_q = data.rewards + (1 - data.dones) * discounts * (next_q - ent_coef * nxt.log_prob)

    critics = Critics(model, False, dtype)
    q, q_cache = critics.forward(obs, data.actions)
    critic_loss = 0.5 * (q - target_q).pow(2).mean(dim=(1, 2)).sum()
    critics.backward_weights((q - target_q) / batch, q_cache)
    model.critic.optimizer.step()

    critics = Critics(model, False, dtype)  # after the step, as SB3's actor loss sees them
    q_pi, pi_cache = critics.forward(obs, pi.action)
    first = q_pi[0] <= q_pi[1]  # torch.min's choice on ties: the first
    actor_loss = (ent_coef * pi.log_prob - torch.where(first, q_pi[0], q_pi[1])).mean()
    g_q = -torch.stack([first, ~first]).to(q_pi.dtype) / batch
    g_action = critics.action_grad(g_q, pi_cache, obs.shape[1])
    g_mean, g_log_std = pi.grads(g_action, ent_coef.expand(batch, 1) / batch)
    actor.backward(g_mean, g_log_std * _clamp_mask(raw[:batch]), cache)
    model.actor.optimizer.step()
    return {"ent_coef": ent_coef, "ent_coef_loss": ent_coef_loss, "critic_loss": critic_loss, "actor_loss": actor_loss}


def polyak(model: SAC) -> None:
    """The target critics' soft update, SB3's arithmetic in two fused calls."""
    with torch.no_grad():
        targets, params = list(model.critic_target.parameters()), list(model.critic.parameters())
        torch._foreach_mul_(targets, 1 - model.tau)
        torch._foreach_add_(targets, params, alpha=model.tau)


def caps_batch(model: SAC, batch_size: int) -> tuple[Tensor, Tensor]:
    """A batch of one-step transitions (observations, next observations), filtered, even from an
    n-step buffer: CAPS compares consecutive states."""
    buffer = model.replay_buffer
    assert buffer is not None
    indices = np.random.randint(0, buffer.buffer_size if buffer.full else buffer.pos, size=batch_size)
    data = ReplayBuffer._get_samples(buffer, indices, env=model._vec_normalize_env)
    return data.observations, data.next_observations


def caps_step(model: SAC, caps: Caps, obs: Tensor, next_obs: Tensor, dtype: torch.dtype) -> Tensor:
    """One actor step on the CAPS loss (SmoothSAC.smoothness_loss's terms): the deterministic
    actions of a state, its successor and its perturbed copy, in one forward pass. Returns the loss."""
    batch = obs.shape[0]
    near = obs + caps.sigma * torch.randn_like(obs)
    actor = Actor(model, dtype)
    mean, _, _, cache = actor.forward(torch.cat([obs, next_obs, near]))
    action = torch.tanh(mean)
    a, a_next, a_near = action[:batch], action[batch : 2 * batch], action[2 * batch :]
    d_next, d_near = a - a_next, a - a_near
    w_t, w_s = caps.temporal, caps.spatial
    loss = w_t * d_next.pow(2).sum(1).mean() + w_s * d_near.pow(2).sum(1).mean()
    g_next, g_near = 2 * w_t * d_next / batch, 2 * w_s * d_near / batch
    g_action = torch.cat([g_next + g_near, -g_next, -g_near])
    actor.backward(g_action * (1 - action.pow(2)), None, cache)
    model.actor.optimizer.step()
    return loss


def train_lean(model: SAC, caps: Caps, gradient_steps: int, batch_size: int, dtype: torch.dtype) -> dict[str, float]:
    """SmoothSAC.train's work for update 'lean': `gradient_steps` SAC steps, then as many CAPS
    steps (SmoothSAC's order). Returns the mean of each loss for the logger."""
    buffer = model.replay_buffer
    assert buffer is not None
    logs: dict[str, list[Tensor]] = {}
    for step in range(gradient_steps):
        losses = sac_step(model, buffer.sample(batch_size, env=model._vec_normalize_env), dtype)
        if step % model.target_update_interval == 0:
            polyak(model)
        for name, value in losses.items():
            logs.setdefault(name, []).append(value.detach().reshape(()))
    if caps.temporal > 0 or caps.spatial > 0:
        for _ in range(gradient_steps):
            logs.setdefault("smoothness_loss", []).append(caps_step(model, caps, *caps_batch(model, batch_size), dtype))
    return {name: float(torch.stack(values).mean()) for name, values in logs.items()}
