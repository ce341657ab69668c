"""Servo pulses out of a Raspberry Pi through an NXP PCA9685 16-channel, 12-bit PWM driver (I2C),
the board the SpotMicro builds use. Written from the PCA9685 datasheet (rev. 4, 2015); tested on
the register bytes only: it has not been run on a robot.

- Frequency: PRE_SCALE = round(osc / (4096 * f)) - 1 with the internal 25 MHz oscillator
  (datasheet 7.3.5); 50 Hz gives 121 (0x79), a frame of 122 * 4096 / 25 MHz = 19.99 ms. PRE_SCALE
  can only be written while MODE1's SLEEP bit is set.
- A channel's pulse: LEDn_ON_L/H and LEDn_OFF_L/H at 0x06 + 4n (7.3.3), 12-bit counts of the
  frame at which the output goes high and low; with ON = 0, OFF = pulse / count length, one count
  being (PRE_SCALE + 1) / 25 MHz = 4.88 µs at 50 Hz (1500 µs -> 307 counts).
- MODE1 auto-increment (AI) lets one I2C block write fill a channel's four registers.

Needs smbus2 (`pip install 'spotbench[robot]'`) for a real bus (spotbench.deploy.i2c); everything
but `Pca9685.open` is pure Python.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from spotbench.deploy.i2c import HardwareError, I2CBus, open_bus

OSCILLATOR_HZ = 25_000_000
COUNTS = 4096
DEFAULT_ADDRESS = 0x40
MODE1, MODE2, LED0_ON_L, ALL_LED_OFF_H, PRE_SCALE = 0x00, 0x01, 0x06, 0xFD, 0xFE
RESTART, AI, SLEEP, ALLCALL = 0x80, 0x20, 0x10, 0x01
OUTDRV = 0x04
FULL = 0x10
"""Bit 4 of LEDn_ON_H / LEDn_OFF_H: output fully on / fully off."""
OSCILLATOR_START_S = 0.0005
"""The oscillator needs at most 500 µs to start after SLEEP is cleared (7.3.1.1)."""


def prescale(frequency_hz: float, oscillator_hz: float = OSCILLATOR_HZ) -> int:
    """PRE_SCALE for an output frequency (datasheet eq. 1); 3-255 is what the chip accepts."""
    value = int(round(oscillator_hz / (COUNTS * frequency_hz))) - 1
    if not 3 <= value <= 255:
        raise ValueError(f"{frequency_hz} Hz needs PRE_SCALE {value}, outside the chip's 3-255 (about 24-1526 Hz)")
    return value


def pulse_counts(pulse_us: np.ndarray, prescale_value: int, oscillator_hz: float = OSCILLATOR_HZ) -> np.ndarray:
    """12-bit OFF counts (ON at 0) for pulse widths in µs; one count is (prescale + 1) / osc."""
    counts = np.rint(np.asarray(pulse_us, dtype=float) * oscillator_hz / ((prescale_value + 1) * 1e6)).astype(int)
    if counts.min(initial=0) < 0 or counts.max(initial=0) >= COUNTS:
        raise ValueError(f"pulse widths {pulse_us} do not fit the {COUNTS}-count frame")
    return counts


def channel_write(channel: int, off: int, on: int = 0) -> tuple[int, list[int]]:
    """The register and the four bytes (ON_L, ON_H, OFF_L, OFF_H) that set one channel."""
    if not 0 <= channel <= 15:
        raise ValueError(f"PCA9685 channel must be 0-15, got {channel}")
    if not (0 <= on < COUNTS and 0 <= off < COUNTS):
        raise ValueError(f"ON/OFF counts must be 0-{COUNTS - 1}, got {on}/{off}")
    return LED0_ON_L + 4 * channel, [on & 0xFF, on >> 8, off & 0xFF, off >> 8]


def setup_writes(frequency_hz: float, oscillator_hz: float = OSCILLATOR_HZ) -> list[list[tuple[int, int]]]:
    """Register writes (register, byte) that set the frame rate and start the outputs, in groups
    to be separated by the oscillator's start-up time: sleep, every output full-off (so that the
    pulses a killed run left in the registers do not come back with the restart), set PRE_SCALE,
    totem-pole outputs, wake with auto-increment; then, 500 µs later, restart the PWM channels."""
    return [
        [
            (MODE1, SLEEP | ALLCALL),
            (ALL_LED_OFF_H, FULL),
            (PRE_SCALE, prescale(frequency_hz, oscillator_hz)),
            (MODE2, OUTDRV),
            (MODE1, AI | ALLCALL),
        ],
        [(MODE1, RESTART | AI | ALLCALL)],
    ]


ABANDON_AFTER = 2
"""Channels in a row whose writes fail before a frame's other writes are left for the next frame:
a bus that hangs each transfer until its timeout then costs two transfers a frame, not twelve."""


class FrameError(OSError):
    """Channels of a frame not written (their outputs keep the last pulse); the errno and
    message are the last failure's."""

    def __init__(self, channels: list[int], cause: OSError) -> None:
        super().__init__(cause.errno, cause.strerror or str(cause))
        self.channels = channels


class Pca9685:
    """A PCA9685 on an I2C bus, sending servo pulse widths every control period."""

    def __init__(
        self,
        bus: I2CBus,
        address: int = DEFAULT_ADDRESS,
        frequency_hz: float = 50.0,
        oscillator_hz: float = OSCILLATOR_HZ,
    ) -> None:
        self.bus, self.address = bus, address
        self.frequency_hz, self.oscillator_hz = frequency_hz, oscillator_hz
        self.prescale = prescale(frequency_hz, oscillator_hz)

    @classmethod
    def open(cls, bus_number: int = 1, address: int = DEFAULT_ADDRESS, frequency_hz: float = 50.0) -> Pca9685:
        """The chip on /dev/i2c-<bus_number> (1 on a Raspberry Pi), set up and running."""
        chip = cls(open_bus(bus_number), address, frequency_hz)
        chip.start()
        return chip

    def check(self, where: str = "") -> None:
        """That a chip answers at the address (MODE1 read back), without changing an output."""
        try:
            self.bus.read_byte_data(self.address, MODE1)
        except OSError as exc:
            raise HardwareError(
                f"no PCA9685 answered at 0x{self.address:02x}{where} ({exc.strerror or exc}): check the wiring "
                "and the address (the A0-A5 solder pads; --pca-address)"
            ) from None

    def start(self, sleep: Callable[[float], None] = time.sleep) -> None:
        """Set the frame rate and start the outputs (setup_writes); `sleep` waits for the oscillator."""
        for i, group in enumerate(setup_writes(self.frequency_hz, self.oscillator_hz)):
            if i:
                sleep(OSCILLATOR_START_S)
            for register, value in group:
                self.bus.write_byte_data(self.address, register, value)

    def write(self, pulse_us: np.ndarray, channels: Sequence[int]) -> None:
        """One pulse width (µs) per channel, e.g. Controller.pulse_widths(q) and the
        calibration's channels. A channel whose write fails keeps its last pulse and the others
        are still written, unless ABANDON_AFTER channels in a row fail (the bus, not a glitch:
        the rest are left as they are, counted failed); then FrameError names the channels not
        written. A write cut off midway may have set some of the channel's four registers: its
        pulse is wrong until a later frame writes it whole."""
        failed: list[int] = []
        error, in_a_row = None, 0
        for channel, off in zip(channels, pulse_counts(pulse_us, self.prescale, self.oscillator_hz).tolist()):
            if in_a_row >= ABANDON_AFTER:
                failed.append(int(channel))
                continue
            register, data = channel_write(int(channel), off)
            try:
                self.bus.write_i2c_block_data(self.address, register, data)
                in_a_row = 0
            except OSError as exc:
                failed.append(int(channel))
                error, in_a_row = exc, in_a_row + 1
        if error is not None:
            raise FrameError(failed, error)

    def off(self, channel: int) -> None:
        """One channel fully off (its OFF_H full-off bit): that servo stops holding."""
        register, _ = channel_write(channel, 0)
        self.bus.write_i2c_block_data(self.address, register, [0, 0, 0, FULL])

    def release(self) -> None:
        """All outputs fully off: the servos stop holding (ALL_LED_OFF_H's full-off bit)."""
        self.bus.write_byte_data(self.address, ALL_LED_OFF_H, FULL)
