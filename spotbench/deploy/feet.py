"""Foot switches on the Raspberry Pi's GPIO header (spotbench.deploy.gpio). Each switch connects
its GPIO line to ground when the foot is down; the line's pull-up holds it high otherwise, so a
closed switch reads active (active-low). Not run on a robot."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from spotbench.deploy.gpio import GPIO_CHIP, import_gpiod, request_lines
from spotbench.errors import UsageError


class Feet(Protocol):
    def read(self) -> np.ndarray:
        """(4,) 1.0 for a foot down (switch closed), 0.0 for a foot up: FL, FR, BL, BR."""
        ...


def parse_lines(text: str) -> list[int]:
    """'17,27,22,23': the BCM GPIO numbers of the FL, FR, BL, BR switches."""
    try:
        lines = [int(word) for word in text.split(",")]
    except ValueError:
        lines = []
    if len(lines) != 4 or len(set(lines)) != 4 or min(lines) < 0:
        raise UsageError(f"--feet {text!r}: expected four different GPIO numbers for FL, FR, BL, BR, e.g. 17,27,22,23")
    return lines


class GpioFeet:
    def __init__(self, lines: Sequence[int], chip: str = GPIO_CHIP) -> None:
        gpiod = import_gpiod("the foot switches")
        from gpiod.line import Bias, Direction, Value

        settings = gpiod.LineSettings(direction=Direction.INPUT, bias=Bias.PULL_UP, active_low=True)
        self._request = request_lines(gpiod, lines, settings, chip)
        self._lines, self._active = list(lines), Value.ACTIVE

    def read(self) -> np.ndarray:
        values = self._request.get_values(self._lines)
        return np.array([1.0 if value == self._active else 0.0 for value in values])
