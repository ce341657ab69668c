"""What the policy sees, and when its commands arrive, under the stress perturbations of
spotbench.sim.perturbations: a fixed delay line (observation delay, action latency) and stuck
sensor readings. Plain numpy; the environment builds them only for a perturbation that is on."""

from __future__ import annotations

from collections import deque

import numpy as np


class DelayLine:
    """Gives back what was put in `steps` calls earlier; until then, what `reset` was given (the
    value at the start of the episode: the reset observation, the servos' reset pose)."""

    def __init__(self, steps: int) -> None:
        self.steps = int(steps)
        self._queue: deque[np.ndarray] = deque()

    def reset(self, first: np.ndarray) -> None:
        self._queue = deque([first] * self.steps)

    def __call__(self, value: np.ndarray) -> np.ndarray:
        self._queue.append(value)
        return self._queue.popleft()


class StuckReadings:
    """RWRL's stuck sensors: at each reading, unless already stuck, the sensor values (where `mask`
    is True) get stuck with `probability` and then hold their last good value for `steps` readings."""

    def __init__(self, probability: float, steps: int, mask: np.ndarray) -> None:
        self.probability = probability
        self.steps = steps
        self.mask = mask
        self._held = np.zeros(mask.shape)
        self._left = 0
        self.stuck_readings = 0
        """Readings held in this episode so far."""

    def reset(self, first: np.ndarray) -> None:
        self._held = first.copy()
        self._left = 0
        self.stuck_readings = 0

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if self._left == 0 and rng.random() < self.probability:
            self._left = self.steps
        if self._left == 0:
            self._held = obs.copy()
            return obs
        self._left -= 1
        self.stuck_readings += 1
        out = obs.copy()
        out[self.mask] = self._held[self.mask]
        return out
