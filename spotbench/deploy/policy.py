"""The exported policy in numpy: observation normalizer, then a stack of dense layers, then the
output squashing that Stable-Baselines3's deterministic `predict` applies.

One description covers the three algorithms (controller.json, "policy" and "normalizer"):
  ARS  one bias-free linear layer, output clipped to the action bounds (sb3-contrib LinearPolicy)
  SAC  the actor's ReLU layers and its mean head, tanh, rescaled to the action bounds
  PPO  the policy network's tanh layers and its action head (the Gaussian's mean), clipped
The normalizer is VecNormalize's observation filter, frozen: clip((obs - mean) / sqrt(var + eps)).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from spotbench.deploy.bundle import ExportError

ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "identity": lambda x: x,
    "relu": lambda x: np.maximum(x, 0.0),
    "tanh": np.tanh,
}
SQUASHES = ("tanh", "clip")
"""tanh: tanh, then rescaled from [-1, 1] to [low, high] (SB3's unscale_action); clip: clipped."""


@dataclass(frozen=True)
class Normalizer:
    """A frozen running mean/std observation filter."""

    mean: np.ndarray
    var: np.ndarray
    epsilon: float
    clip: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip)


@dataclass(frozen=True)
class Layer:
    weight: np.ndarray
    """(out, in), as torch stores it."""
    bias: np.ndarray | None
    activation: str


class MlpPolicy:
    """Observation -> deterministic action, in float64."""

    def __init__(
        self, layers: list[Layer], squash: str, low: np.ndarray, high: np.ndarray, normalizer: Normalizer | None = None
    ) -> None:
        self.layers = layers
        self.squash = squash
        self.low, self.high = low, high
        self.normalizer = normalizer
        self._steps = [(layer.weight, layer.bias, ACTIVATIONS[layer.activation]) for layer in layers]

    @property
    def observation_dim(self) -> int:
        return int(self.layers[0].weight.shape[1])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if self.normalizer is not None:
            x = self.normalizer(x)
        for weight, bias, activation in self._steps:
            x = weight @ x
            if bias is not None:
                x = x + bias
            x = activation(x)
        if self.squash == "tanh":
            return self.low + 0.5 * (np.tanh(x) + 1.0) * (self.high - self.low)
        return np.clip(x, self.low, self.high)

    @classmethod
    def from_spec(
        cls, policy: dict[str, Any], normalizer: dict[str, Any] | None, arrays: dict[str, np.ndarray]
    ) -> MlpPolicy:
        """Build from controller.json's "policy" and "normalizer" entries; every shape checked."""

        def array(key: str) -> np.ndarray:
            if key not in arrays:
                raise ExportError(f"controller.json names array {key!r}, which the array file lacks")
            return arrays[key]

        layers = []
        width = None
        for i, entry in enumerate(policy["layers"]):
            weight = array(entry["weight"])
            bias = array(entry["bias"]) if entry.get("bias") is not None else None
            if (
                weight.ndim != 2
                or (width is not None and weight.shape[1] != width)
                or (bias is not None and bias.shape != weight.shape[:1])
            ):
                raise ExportError(
                    f"policy layer {i}: weight {weight.shape} and bias {None if bias is None else bias.shape} "
                    "do not chain"
                )
            if entry["activation"] not in ACTIVATIONS:
                raise ExportError(
                    f"policy layer {i}: unknown activation {entry['activation']!r} (known: {', '.join(ACTIVATIONS)})"
                )
            layers.append(Layer(weight, bias, entry["activation"]))
            width = weight.shape[0]
        if not layers:
            raise ExportError("controller.json describes a policy without layers")
        if policy["squash"] not in SQUASHES:
            raise ExportError(f"unknown output squashing {policy['squash']!r} (known: {', '.join(SQUASHES)})")
        low, high = np.array(policy["action_low"], dtype=float), np.array(policy["action_high"], dtype=float)
        if low.shape != (width,) or high.shape != (width,):
            raise ExportError(
                f"action bounds have {low.shape} and {high.shape} values; the last layer has {width} outputs"
            )
        norm = None
        if normalizer is not None:
            norm = Normalizer(
                array(normalizer["mean"]),
                array(normalizer["var"]),
                float(normalizer["epsilon"]),
                float(normalizer["clip"]),
            )
            if norm.mean.shape != (layers[0].weight.shape[1],) or norm.var.shape != norm.mean.shape:
                raise ExportError(
                    f"normalizer statistics {norm.mean.shape}, {norm.var.shape} "
                    f"do not fit the policy's {layers[0].weight.shape[1]} inputs"
                )
        return cls(layers, policy["squash"], low, high, norm)
