"""A first-order low-pass filter between the policy and the gait, the same in the simulator and
on the robot (spotbench.deploy).

Why: exploration noise and a network's response to sensor noise arrive at 50 Hz as white
jitter on the 14 actions; through the gait, IK and the servos that becomes joint jerk and foot
placement noise, which eq. 5 charges. On the open-loop gait over 4 flat seeds (return 213), i.i.d.
action noise of std 0.2 returns -300 unfiltered and +22 through this filter at 3.4 Hz; std 0.05,
+84 and +179. Real-robot RL on hobby servos filters its actions for the same reason (the
motion_imitation codebase: 4 Hz Butterworth; spot_mini_mini: an exponential average).
"""

from __future__ import annotations

import math

import numpy as np


class ActionFilter:
    """y_t = y_(t-1) + alpha (a_t - y_(t-1)), alpha = 1 - exp(-2 pi f_c dt); f_c <= 0 passes
    actions through. The state starts at the zero action (the open-loop gait) at every reset."""

    def __init__(self, cutoff_hz: float, dt: float, size: int) -> None:
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt) if cutoff_hz > 0 else 1.0
        self.state = np.zeros(size)

    def reset(self) -> None:
        self.state = np.zeros_like(self.state)

    def __call__(self, action: np.ndarray) -> np.ndarray:
        """The filtered action (a new array)."""
        self.state = self.state + self.alpha * (np.asarray(action, dtype=float) - self.state)
        return self.state.copy()
