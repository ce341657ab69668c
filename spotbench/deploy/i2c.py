"""The I2C bus the robot's chips hang on: what the drivers need of it (the four smbus2.SMBus
methods they call), opening a real one, and the one error a chip that is missing or wrong gives.

smbus2 is imported only by `open_bus`, so that the rest of the robot side (and the emulated
rehearsal, spotbench.evaluate.rehearsal, which passes its own bus) runs with numpy alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from spotbench.errors import UsageError


class I2CBus(Protocol):
    """The smbus2.SMBus methods the drivers call; an absent device raises OSError, as smbus2 does
    (errno 121, remote I/O error, on a Raspberry Pi)."""

    def read_byte_data(self, i2c_addr: int, register: int) -> int: ...

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> Any: ...

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]: ...

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int]) -> Any: ...


class HardwareError(UsageError):
    """A chip that does not answer, or is not the chip expected: one line naming the address,
    the bus and what answered."""


def open_bus(number: int) -> I2CBus:
    """/dev/i2c-<number> through smbus2 (1 is the header's SDA1/SCL1 pins on a Raspberry Pi)."""
    try:
        from smbus2 import SMBus
    except ImportError:
        raise ModuleNotFoundError("the I2C bus needs smbus2: pip install 'spotbench[robot]'", name="smbus2") from None
    try:
        bus: I2CBus = SMBus(number)
    except FileNotFoundError:
        raise HardwareError(
            f"no I2C bus /dev/i2c-{number}: enable I2C (raspi-config, Interface Options) or pass --bus"
        ) from None
    except PermissionError:
        raise HardwareError(
            f"no permission to open /dev/i2c-{number}: add your user to the i2c group (sudo adduser $USER i2c)"
        ) from None
    return bus


def address(text: str) -> int:
    """A 7-bit I2C address as people write one: 0x40, 64, 0o100."""
    try:
        value = int(text, 0)
    except ValueError:
        raise ValueError(f"{text!r} is not an I2C address (e.g. 0x40)") from None
    if not 0x03 <= value <= 0x77:
        raise ValueError(f"{text!r} is outside the 7-bit I2C address range 0x03-0x77")
    return value
