"""Hobby-servo actuator model: the servo chip's position loop, the motor's torque-speed line, a
deadband, a transport delay and the joint limits, applied as joint torque every physics step.

A position servo is a DC motor behind a gearbox, driven by an H-bridge whose duty cycle comes from
an internal position loop. Per joint, with e the (delayed) position error and w the joint speed:

    e'  = e minus the deadband (errors inside it are ignored)
    u   = clip(kp*e' - kv*w, -1, 1)                 servo chip, duty in [-1, 1], every update_period
    tau = tau_s(V) * u  -  (tau_s/w0 + b) * w        motor torque-speed line and viscous friction
    |tau_s(V) * u - (tau_s/w0) * w| <= tau_s(V)      current limit (checked at each chip update)

tau_s and w0 follow the datasheet's two-point line in the supply voltage V (see
spotbench.robot.spec.ServoRating), so an emptier battery gives a weaker, slower servo. The command
reaches the servo after a transport delay.

Split of the work: the duty torque tau_s*u is computed here and held between chip updates; the
velocity-proportional part, back-EMF plus the randomised viscous friction b, is PyBullet's joint
damping, applied inside every physics step. PyBullet applies that damping explicitly, which is
stable only while dt·lambda_max(M^-1 D) < 2; the motor's reflected rotor inertia (the armature,
ServoRating.armature), which the world adds to each joint, keeps that product below 0.8 over the
whole joint range and every randomisation draw, and gives the servo its mechanical bandwidth.
This replaces what prior art did, PyBullet's POSITION_CONTROL with a 100 N·m force, which
neither lags nor saturates.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence

import numpy as np

from spotbench.robot.spec import ServoRating


class ServoBank:
    """All servos of the robot. Pure Python and numpy, no simulator inside: the same model can be
    fitted to a real servo's logged response."""

    def __init__(
        self, rating: ServoRating, lower: np.ndarray, upper: np.ndarray, physics_dt: float, torque_scale: float = 1.0
    ) -> None:
        self.rating = rating
        self.torque_scale = float(torque_scale)
        """The stall torque's share of the datasheet's (a stress perturbation; 1: the datasheet's)."""
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.delay_steps = int(round(rating.delay / physics_dt))
        self.update_steps = max(1, int(round(rating.update_period / physics_dt)))
        """Physics steps per servo-chip update."""
        self._pending: deque[tuple[int, np.ndarray]] = deque()
        self._step = 0
        self.target = np.zeros_like(self.lower)
        self.drive: list[float] = [0.0] * len(self.lower)
        """The duty torques tau_s*u being applied now (N·m)."""
        self.torque: list[float] = [0.0] * len(self.lower)
        """Total servo torques at the last update: drive minus back-EMF and viscous damping."""
        self.power = 0.0
        """Mechanical power sum |tau * qd| at the last update (W)."""
        self.set_supply(rating.rated_voltage, 0.0)

    @property
    def target(self) -> np.ndarray:
        """The position targets the servos track now (commands older than the delay)."""
        return self._target

    @target.setter
    def target(self, value: np.ndarray) -> None:
        self._target = value
        self._target_list = value.tolist()

    @property
    def back_emf_damping(self) -> float:
        """tau_s / w0 (N·m·s/rad): the motor's own speed-proportional torque loss."""
        return self.stall_torque / self.no_load_speed

    @property
    def joint_damping(self) -> float:
        """Total velocity-proportional torque per rad/s that the simulator must apply."""
        return self.back_emf_damping + self.damping

    def set_supply(self, voltage: float, damping: float) -> None:
        """Set the battery voltage (V) feeding every servo and the joints' viscous damping
        (N·m·s/rad); both are drawn per episode by domain randomisation."""
        self.voltage = float(voltage)
        self.damping = float(damping)
        self.stall_torque = self.rating.stall_torque_at(voltage) * self.torque_scale  # x * 1.0 is x, bit for bit
        self.no_load_speed = self.rating.no_load_speed_at(voltage)

    def reset(self, target: np.ndarray) -> None:
        """Hold `target` from now on, with nothing in flight (start of an episode)."""
        self._pending.clear()
        self._step = 0
        self.target = np.clip(np.asarray(target, dtype=float), self.lower, self.upper)
        self.drive = [0.0] * len(self.lower)
        self.torque = [0.0] * len(self.lower)
        self.power = 0.0

    def command(self, target: np.ndarray) -> None:
        """Send new position targets; they take effect `delay_steps` physics steps from now.
        Targets are bounded to the joint limits, as the servo's pulse range is."""
        clipped = np.clip(np.asarray(target, dtype=float), self.lower, self.upper)
        if self.delay_steps == 0:
            self.target = clipped
        else:
            self._pending.append((self._step + self.delay_steps, clipped))

    def due(self) -> bool:
        """Whether the servo chip updates its drive at this physics step."""
        return self._step % self.update_steps == 0

    def tick(self, steps: int = 1) -> None:
        """Advance the servo clock by `steps` physics steps."""
        self._step += steps

    def steps_to_update(self) -> int:
        """Physics steps from now to the chip's next update (update_steps when one is due now)."""
        return self.update_steps - self._step % self.update_steps

    def update_from_states(self, states: Iterable[Sequence[float]]) -> list[float]:
        """The chip's update: new duty torques, held until the next update, from rows that start
        (position, speed, ...), as PyBullet's getJointStates returns them. A plain loop over the 12
        joints: at this size it beats numpy, whose per-call overhead dominates, and it runs
        hundreds of times per simulated second."""
        pending = self._pending
        while pending and pending[0][0] <= self._step:
            self.target = pending.popleft()[1]
        r = self.rating
        band, kp, kv = r.deadband, r.position_gain, r.velocity_gain
        stall, emf, damping = self.stall_torque, self.back_emf_damping, self.joint_damping
        drive = []
        torque = []
        power = 0.0
        for target, state in zip(self._target_list, states):
            angle, speed = state[0], state[1]
            error = target - angle
            if error > band:
                error -= band
            elif error < -band:
                error += band
            else:
                error = 0.0
            duty = kp * error - kv * speed
            tau = stall * (1.0 if duty > 1.0 else (-1.0 if duty < -1.0 else duty))
            # Current limit on the motor's total torque (duty torque minus back-EMF).
            high, low = stall + emf * speed, -stall + emf * speed
            tau = high if tau > high else (low if tau < low else tau)
            drive.append(tau)
            tau -= damping * speed
            torque.append(tau)
            power += abs(tau * speed)
        self.drive = drive
        self.torque = torque
        self.power = power
        return drive
