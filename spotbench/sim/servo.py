"""Hobby-servo actuator model, evaluated every physics step and applied as joint torque.

A position servo is a DC motor behind a gearbox, driven by an H-bridge whose duty cycle comes from
an internal position loop. Per joint, with e the (delayed) position error and w the joint speed:

    e'  = e minus the deadband (errors inside it are ignored)
    u   = clip(kp*e' - kv*w, -1, 1)                       internal loop, duty in [-1, 1]
    tau = clip(tau_s(V) * (u - w / w0(V)), -tau_s, tau_s)  motor torque-speed line, current limit
    tau = tau - b*w                                        viscous friction (randomised)

tau_s and w0 scale linearly with the supply voltage V (a DC motor's stall torque and no-load speed
both grow with V), so an emptier battery gives a weaker, slower servo. The command reaches the
servo after a transport delay. This replaces what prior art did, PyBullet's POSITION_CONTROL with
a 100 N·m force, which is not a servo at all: it neither lags nor saturates.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from spotbench.robot.spec import ServoRating


class ServoBank:
    """All servos of the robot, vectorised over joints. Pure numpy: no simulator inside, so the
    same model can be fitted to and compared against a real servo's logged response."""

    def __init__(self, rating: ServoRating, lower: np.ndarray, upper: np.ndarray, physics_dt: float) -> None:
        self.rating = rating
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.delay_steps = int(round(rating.delay / physics_dt))
        self._pending: deque[tuple[int, np.ndarray]] = deque()
        self._step = 0
        self._target = np.zeros_like(self.lower)
        self._target_list = self._target.tolist()
        self.set_supply(rating.rated_voltage, 0.0)

    def set_supply(self, voltage: float, damping: float) -> None:
        """Set the battery voltage (V) feeding every servo and the joints' viscous damping
        (N·m·s/rad); both are drawn per episode by domain randomisation."""
        scale = voltage / self.rating.rated_voltage
        self.voltage = float(voltage)
        self.damping = float(damping)
        self.stall_torque = self.rating.stall_torque * scale
        self.no_load_speed = self.rating.no_load_speed * scale
        # Per unit of joint speed: back-EMF (tau_s / w0, voltage independent) plus the loop's kv.
        self._emf = 1.0 / self.no_load_speed

    @property
    def target(self) -> np.ndarray:
        """The position targets the servos are tracking now (after the delay)."""
        return self._target

    @target.setter
    def target(self, value: np.ndarray) -> None:
        self._target = value
        self._target_list = value.tolist()

    def reset(self, target: np.ndarray) -> None:
        """Hold `target` from now on, with nothing in flight (start of an episode)."""
        self._pending.clear()
        self._step = 0
        self.target = np.clip(np.asarray(target, dtype=float), self.lower, self.upper)

    def command(self, target: np.ndarray) -> None:
        """Send new position targets; they take effect `delay_steps` physics steps from now.
        Targets are bounded to the joint limits, as the servo's pulse range is."""
        clipped = np.clip(np.asarray(target, dtype=float), self.lower, self.upper)
        if self.delay_steps == 0:
            self.target = clipped
        else:
            self._pending.append((self._step + self.delay_steps, clipped))

    def torque(self, q: Sequence[float], qd: Sequence[float]) -> tuple[list[float], float]:
        """Joint torques for this physics step from joint positions and speeds, and the
        mechanical power the servos deliver, sum |tau * qd| (W). Advances the servo clock by
        one physics step.

        A plain loop over the 12 joints: it runs every physics step, and on 12-element inputs it
        is faster than numpy (whose per-call overhead dominates at this size)."""
        pending = self._pending
        while pending and pending[0][0] <= self._step:
            self.target = pending.popleft()[1]
        self._step += 1
        r = self.rating
        band, kp, kv = r.deadband, r.position_gain, r.velocity_gain
        stall, emf, damping = self.stall_torque, self._emf, self.damping
        torques = []
        power = 0.0
        for target, angle, speed in zip(self._target_list, q, qd):
            error = target - angle
            if error > band:
                error -= band
            elif error < -band:
                error += band
            else:
                error = 0.0
            duty = kp * error - kv * speed
            duty = 1.0 if duty > 1.0 else (-1.0 if duty < -1.0 else duty)
            tau = stall * (duty - emf * speed)
            tau = stall if tau > stall else (-stall if tau < -stall else tau)
            tau -= damping * speed
            torques.append(tau)
            power += abs(tau * speed)
        return torques, power
