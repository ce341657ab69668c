"""The Raspberry Pi's GPIO header through the libgpiod v2 Python bindings (`pip install gpiod`),
imported only when a line is configured (foot switches, the PCA9685's output-enable pin), so that
the rest of the robot side runs without them. One place words their two errors: the bindings
missing, a line that cannot be claimed."""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

from spotbench.errors import UsageError

GPIO_CHIP = "/dev/gpiochip0"
"""The header's GPIO controller on a Raspberry Pi 3/4 and, with current kernels, on a Pi 5."""
CONSUMER = "spotbench"
"""The name the kernel shows for lines spotbench holds (gpioinfo)."""


def import_gpiod(what: str) -> ModuleType:
    """The gpiod module; its absence is one line saying what needs it."""
    try:
        import gpiod
    except ModuleNotFoundError:
        raise UsageError(f"{what}: the libgpiod v2 Python bindings are not installed (pip install gpiod)") from None
    return gpiod


def request_lines(gpiod: ModuleType, lines: Sequence[int], settings: Any, chip: str = GPIO_CHIP) -> Any:
    """Claim `lines` (BCM numbers) with one gpiod.LineSettings; a line that is not there or is
    held by another program is one line."""
    try:
        return gpiod.request_lines(chip, consumer=CONSUMER, config={tuple(lines): settings})
    except OSError as exc:
        raise UsageError(f"cannot claim GPIO lines {list(lines)} on {chip}: {exc.strerror or exc}") from None
