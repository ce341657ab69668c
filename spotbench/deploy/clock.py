"""Time for the robot's loop, behind one small interface, so that the same loop runs on the
robot's monotonic clock and, in the rehearsal (spotbench.evaluate.rehearsal), on the simulator's
time, where "sleeping" is stepping the physics."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a clock that never jumps (not wall-clock time, which NTP may step)."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at `t` (at once if it has passed)."""
        ...


class MonotonicClock:
    """The robot's clock: time.monotonic and time.sleep."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def sleep_for(clock: Clock, seconds: float) -> None:
    """A relative wait on `clock` (chip start-up times)."""
    clock.sleep_until(clock.now() + seconds)
