"""The fixed-rate loop's timekeeping: absolute deadlines, overruns, late steps.

Tick k is due at start + k * dt, whatever the steps before it took, so the loop does not drift the
way `sleep(dt)` after the work does (the work's time adds up). A step is *late* when its command is
ready more than `late_margin` after its deadline: the readings it was computed from are that old,
and the loop holds the last command instead of sending it (the PCA9685 keeps repeating the
previous pulses). A step *overruns* when its work ends after the next deadline; when it ends
beyond the next deadline plus the margin as well, the deadlines already passed are skipped
(counted as missed) rather than run back to back, each late.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spotbench.deploy.clock import Clock

LATE_MARGIN_FRACTION = 0.5
"""The late margin as a fraction of the control period: 10 ms at 50 Hz, several times what a step
normally needs (reading the IMU, the policy, writing 12 channels: ~2 ms on a 400 kHz I2C bus,
~8 ms at the Raspberry Pi's default 100 kHz)."""


@dataclass(frozen=True)
class Tick:
    index: int
    deadline: float
    woke: float
    period: float
    """woke minus the previous tick's woke (nan for the first): the achieved period."""


class Schedule:
    """Deadlines start + k * dt from the moment it is made, and the counts of what went wrong."""

    def __init__(self, clock: Clock, dt: float, late_margin: float | None = None) -> None:
        self.clock, self.dt = clock, dt
        self.late_margin = LATE_MARGIN_FRACTION * dt if late_margin is None else late_margin
        self.start = clock.now()
        self.overruns = self.missed = self.held = 0
        self._k = 0
        self._last_woke = math.nan

    def wait(self) -> Tick:
        """Sleep until the next deadline."""
        deadline = self.start + self._k * self.dt
        self.clock.sleep_until(deadline)
        woke = self.clock.now()
        tick = Tick(self._k, deadline, woke, woke - self._last_woke)
        self._last_woke = woke
        return tick

    def late(self, tick: Tick) -> bool:
        """Whether a command ready now is too old to send (counted as held)."""
        late = self.clock.now() - tick.deadline > self.late_margin
        self.held += late
        return late

    def finish(self, tick: Tick) -> float:
        """End the tick's work: count an overrun, skip the deadlines that are long gone; returns
        the time the work ended."""
        end = self.clock.now()
        self.overruns += end > tick.deadline + self.dt
        following = tick.index + 1
        if end > self.start + following * self.dt + self.late_margin:
            following = math.floor((end - self.start) / self.dt) + 1
            self.missed += following - tick.index - 1
        self._k = following
        return end
