"""The GPIO side of the robot (foot switches, the PCA9685's OE pin) against a stand-in for the
libgpiod v2 bindings, which this machine lacks: it records what spotbench asks of gpiod's
documented API (request_lines, LineSettings, set_value, get_values), so that the line settings
and values are checked, though not the kernel's answer to them."""

from __future__ import annotations

import dataclasses
import enum
import sys
import types

import numpy as np
import pytest

from spotbench.deploy.feet import GpioFeet
from spotbench.deploy.output_enable import GpioOutputEnable
from spotbench.errors import UsageError


class _Request:
    def __init__(self, chip: str, consumer: str, config: dict) -> None:
        self.chip, self.consumer, self.config = chip, consumer, config
        self.values: dict[int, object] = {}
        for lines, settings in config.items():
            for line in lines:
                self.values[line] = settings.output_value

    def set_value(self, line: int, value: object) -> None:
        assert line in self.values, "a line that was not requested"
        self.values[line] = value

    def get_values(self, lines: list[int]) -> list[object]:
        return [self.values[line] for line in lines]


@pytest.fixture
def gpiod(monkeypatch):
    """A `gpiod` module with `gpiod.line`: LineSettings keeps its keywords, request_lines returns
    a _Request (and raises OSError for line 99, as for a line another program holds)."""
    line = types.ModuleType("gpiod.line")
    line.Direction = enum.Enum("Direction", "AS_IS INPUT OUTPUT")
    line.Bias = enum.Enum("Bias", "AS_IS DISABLED PULL_UP PULL_DOWN")
    line.Value = enum.Enum("Value", "INACTIVE ACTIVE")
    module = types.ModuleType("gpiod")
    module.line = line
    module.requests = []

    @dataclasses.dataclass
    class LineSettings:  # the fields of gpiod v2's LineSettings: an unknown keyword is a TypeError
        direction: object = None
        edge_detection: object = None
        bias: object = None
        drive: object = None
        active_low: bool = False
        debounce_period: object = None
        event_clock: object = None
        output_value: object = None

        @property
        def kwargs(self) -> dict:
            return {k: v for k, v in dataclasses.asdict(self).items() if v not in (None, False)}

    def request_lines(chip: str, consumer: str, config: dict) -> _Request:
        if any(99 in lines for lines in config):
            raise OSError(16, "Device or resource busy")
        module.requests.append(_Request(chip, consumer, config))
        return module.requests[-1]

    module.LineSettings, module.request_lines = LineSettings, request_lines
    monkeypatch.setitem(sys.modules, "gpiod", module)
    monkeypatch.setitem(sys.modules, "gpiod.line", line)
    return module


def test_the_oe_pin_is_claimed_high_and_follows_enable_and_disable(gpiod):
    oe = GpioOutputEnable(4)
    (request,) = gpiod.requests
    (settings,) = request.config.values()
    Direction, Value = gpiod.line.Direction, gpiod.line.Value
    assert request.chip == "/dev/gpiochip0" and request.consumer == "spotbench" and list(request.config) == [(4,)]
    # active-low output, claimed inactive: the pin high, the board's outputs off
    assert settings.kwargs == {"direction": Direction.OUTPUT, "active_low": True, "output_value": Value.INACTIVE}
    oe.enable()
    assert request.values[4] is Value.ACTIVE  # pin low: outputs on
    oe.disable()
    assert request.values[4] is Value.INACTIVE


def test_the_foot_switches_read_active_low_inputs_with_pull_ups(gpiod):
    feet = GpioFeet([17, 27, 22, 23])
    (request,) = gpiod.requests
    (settings,) = request.config.values()
    line = gpiod.line
    assert settings.kwargs == {"direction": line.Direction.INPUT, "bias": line.Bias.PULL_UP, "active_low": True}
    down, up = line.Value.ACTIVE, line.Value.INACTIVE
    request.values.update({17: down, 27: up, 22: up, 23: down})
    assert np.array_equal(feet.read(), [1.0, 0.0, 0.0, 1.0])


def test_a_busy_line_or_missing_bindings_is_one_line(gpiod, monkeypatch):
    with pytest.raises(UsageError, match=r"^cannot claim GPIO lines \[99\] on /dev/gpiochip0: Device or resource busy"):
        GpioOutputEnable(99)
    monkeypatch.setitem(sys.modules, "gpiod", None)  # `import gpiod` now fails as on a machine without it
    with pytest.raises(UsageError, match=r"^the output-enable pin: the libgpiod v2 Python bindings are not installed"):
        GpioOutputEnable(4)
    with pytest.raises(UsageError, match=r"^the foot switches: the libgpiod"):
        GpioFeet([17, 27, 22, 23])
