"""The I2C bus the robot's chips hang on: what the drivers need of it (the four smbus2.SMBus
methods they call), opening a real one, the one error a chip that is missing or wrong gives, and
how long a chip may stop answering before that is an outage rather than a transient error.

smbus2 is imported only by `open_bus`, so that the rest of the robot side (and the emulated
rehearsal, spotbench.evaluate.rehearsal, which passes its own bus) runs with numpy alone.
"""

from __future__ import annotations

import errno
import fcntl
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

from spotbench.errors import UsageError

T = TypeVar("T")


class I2CBus(Protocol):
    """The smbus2.SMBus methods the drivers call; an absent device raises OSError, as smbus2 does
    (errno 121, remote I/O error, on a Raspberry Pi)."""

    def read_byte_data(self, i2c_addr: int, register: int) -> int: ...

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> Any: ...

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]: ...

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int]) -> Any: ...


TRANSFER_ATTEMPTS = 2
"""Tries of each of the loop's transfers before it counts as failed: a second try at once (a
burst read or a channel write is well under 2 ms at 100 kHz) gets through most transient
errors, which seldom strike twice in a row. A transfer that timed out is not tried again: the
bus is hanging, and a second wait would only hold the servos longer without control."""
BUS_TIMEOUT_S = 0.05
"""What `open_bus` sets the adapter's transfer timeout to (the I2C_TIMEOUT ioctl; the kernel's
default on a Raspberry Pi is about 1 s): a transfer takes under 2 ms, so a bus that hangs is
known within 50 ms rather than after the servos held their pose for seconds."""
I2C_TIMEOUT = 0x0702
"""linux/i2c-dev.h: set the adapter's timeout, in units of 10 ms."""
MAX_SILENCE_S = 0.1
"""How long (s) a chip may fail the loop's transfers, each after its TRANSFER_ATTEMPTS, and be
ridden out, from the first failure with nothing through since: 5 ticks at the 50 Hz control
rate, the 6th failing tick is an outage. On a Raspberry Pi an I2C transfer fails now and then
(errno 121 or 5: a servo's current spike on the ground, a weak pull-up), and dropping the robot
for one would cost more than the failure does: a failed IMU read holds the last reading for a
tick, as the stress suite's stuck readings hold every sensor for 100 ms (committed verdict
study: a 2-10 % chance per step of such a hold cost the policies 4-7 % of their return), and a
failed channel write holds that servo's last pulse, as a late command holds all of them. Time,
not a count, so that a bus whose transfers hang until the adapter's timeout is an outage at its
first failure. Past it: a silent IMU stops the walk (the sit-down needs no IMU); a PCA9685
channel silent that long ends the run with the release."""


class Silence:
    """How long a chip (or one of its channels) has been failing: `failed` at each failure,
    `through` at each success."""

    def __init__(self) -> None:
        self.since: float | None = None

    def failed(self, due: float, now: float) -> bool:
        """A failure of the attempt due at `due`, seen at `now`: whether the silence has lasted
        MAX_SILENCE_S (an outage)."""
        if self.since is None:
            self.since = due
        return self.lasted(now) >= MAX_SILENCE_S

    def lasted(self, now: float) -> float:
        """s of silence until `now` (0 while the chip answers)."""
        return 0.0 if self.since is None else now - self.since

    def through(self) -> None:
        self.since = None


class HardwareError(UsageError):
    """A chip that does not answer, or is not the chip expected: one line naming the address,
    the bus and what answered."""


class RetryingBus:
    """A bus whose block transfers (the loop's kind: the IMU's bursts, the servo channels' writes)
    are tried again at once when they fail (not when they timed out), TRANSFER_ATTEMPTS tries in
    all, the last try's error raised; `retries` counts the second tries that were needed (a noisy
    bus shows there first). Byte transfers (the chips' set-up) are passed through: a set-up that
    fails is refused whole."""

    def __init__(self, bus: I2CBus) -> None:
        self.bus = bus
        self.retries = 0

    def _retried(self, transfer: Callable[..., T], *args: Any) -> T:
        for _ in range(TRANSFER_ATTEMPTS - 1):
            try:
                return transfer(*args)
            except OSError as exc:
                if exc.errno == errno.ETIMEDOUT:
                    raise
                self.retries += 1
        return transfer(*args)

    def read_byte_data(self, i2c_addr: int, register: int) -> int:
        return self.bus.read_byte_data(i2c_addr, register)

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> Any:
        return self.bus.write_byte_data(i2c_addr, register, value)

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]:
        return self._retried(self.bus.read_i2c_block_data, i2c_addr, register, length)

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int]) -> Any:
        return self._retried(self.bus.write_i2c_block_data, i2c_addr, register, data)


def open_bus(number: int) -> I2CBus:
    """/dev/i2c-<number> through smbus2 (1 is the header's SDA1/SCL1 pins on a Raspberry Pi)."""
    try:
        from smbus2 import SMBus
    except ImportError:
        raise ModuleNotFoundError("the I2C bus needs smbus2: pip install 'spotbench[robot]'", name="smbus2") from None
    try:
        opened = SMBus(number)
    except FileNotFoundError:
        raise HardwareError(
            f"no I2C bus /dev/i2c-{number}: enable I2C (raspi-config, Interface Options) or pass --bus"
        ) from None
    except PermissionError:
        raise HardwareError(
            f"no permission to open /dev/i2c-{number}: add your user to the i2c group (sudo adduser $USER i2c)"
        ) from None
    try:
        if opened.fd is not None:
            fcntl.ioctl(opened.fd, I2C_TIMEOUT, round(BUS_TIMEOUT_S / 0.01))
    except OSError:
        pass  # an adapter that keeps its own timeout: transfers still end, later
    bus: I2CBus = opened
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
