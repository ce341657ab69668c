"""The PCA9685's output-enable pin (OE, active low) on a GPIO line: the way to stop every servo
pulse that does not go through I2C. With OE high the chip drives all its outputs low (MODE2's
OUTNE bits are 00, as spotbench.deploy.pca9685 sets them), whatever its registers hold, so the
servos get no pulse and go limp; that still works when the bus, or the chip's I2C side, does not
answer, which is exactly when the full-off write of the release cannot get through.

The line is claimed high (outputs off) and stays so through the set-up; `enable` pulls it low
once the chip is running, `disable` raises it again at the release. Wire a GPIO line to the
board's OE pin (`robot run --oe-pin N`); boards that pull OE low on their own (most breakouts
do, so that the pin is optional) then follow the Pi. Not run on a robot."""

from __future__ import annotations

from typing import Protocol

from spotbench.deploy.gpio import GPIO_CHIP, import_gpiod, request_lines


class OutputEnable(Protocol):
    def enable(self) -> None:
        """OE low: the outputs follow the chip's registers."""
        ...

    def disable(self) -> None:
        """OE high: every output low at once, the servos unpowered by pulses."""
        ...


class GpioOutputEnable:
    """OE on BCM line `line`, claimed as an active-low output whose initial value is inactive
    (high: outputs off)."""

    def __init__(self, line: int, chip: str = GPIO_CHIP) -> None:
        gpiod = import_gpiod("the output-enable pin")
        from gpiod.line import Direction, Value

        settings = gpiod.LineSettings(direction=Direction.OUTPUT, active_low=True, output_value=Value.INACTIVE)
        self._request = request_lines(gpiod, [line], settings, chip)
        self._line, self._value = line, Value

    def enable(self) -> None:
        self._request.set_value(self._line, self._value.ACTIVE)

    def disable(self) -> None:
        self._request.set_value(self._line, self._value.INACTIVE)
