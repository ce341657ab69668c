"""The body-velocity command that steers the gait (issue 41), and how a person writes one.

A command is what an operator asks of the robot, in its own body axes and units: forward speed
vx (m/s, + forward), lateral speed vy (m/s, + to the left) and yaw rate wz (rad/s, + counter-
clockwise seen from above). The gait (spotbench.gait.bezier.BezierGait.set_command) turns it into
foot motion; the environment (spotbench.envs, `commands=True`) puts it in the observation; on the
robot a command source (deploy/) produces one. The text forms here are shared by `spotbench walk
--command/--commands` and by the robot side, which may import gait/ but not the simulator:

    "0.2,0,0"                          one command: vx,vy,wz
    "0.2,0,0@0 0,0,0.8@4 0,0,0@8"      a timed sequence: command@seconds, first at 0, times
                                       strictly increasing; each holds until the next

Pure Python: no numpy needed, nothing here imports the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

COMMAND_DIM = 3
"""Values of a command (vx, vy, wz): what the observation gains with commands on."""
COMMAND_NAMES: tuple[str, ...] = ("vx", "vy", "wz")
COMMAND_UNITS: tuple[str, ...] = ("m/s", "m/s", "rad/s")


class Command(NamedTuple):
    """A body-velocity command: body axes, planar, the yaw rate about the vertical."""

    vx: float = 0.0
    """Forward speed (m/s), + forward."""
    vy: float = 0.0
    """Lateral speed (m/s), + to the left."""
    wz: float = 0.0
    """Yaw rate (rad/s), + counter-clockwise seen from above."""

    @classmethod
    def of(cls, values: Sequence[float]) -> Command:
        """A command from any three numbers (a tuple, list or array); ValueError naming the
        trouble for another count or a value that is not finite."""
        if isinstance(values, Command):
            return values
        try:
            items = [float(v) for v in values]
        except (TypeError, ValueError):
            raise ValueError(f"a command is {COMMAND_DIM} numbers (vx, vy, wz), got {values!r}") from None
        if len(items) != COMMAND_DIM:
            raise ValueError(f"a command is {COMMAND_DIM} numbers (vx, vy, wz), got {len(items)}: {values!r}")
        for name, value in zip(COMMAND_NAMES, items):
            if not math.isfinite(value):
                raise ValueError(f"command {name} is {value}: a command must be finite")
        return cls(*items)

    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.wz == 0.0

    def __str__(self) -> str:
        return f"{self.vx:g},{self.vy:g},{self.wz:g}"


CommandSequence = list[tuple[float, Command]]
"""(start time in seconds, command) pairs, the first at 0, times strictly increasing."""


def parse_command(text: str) -> Command:
    """'VX,VY,WZ' (m/s, m/s, rad/s) -> Command; ValueError naming the bad text."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != COMMAND_DIM or not all(parts):
        raise ValueError(f"command {text!r} is not VX,VY,WZ (three numbers, e.g. 0.2,0,0.5)")
    try:
        return Command.of([float(p) for p in parts])
    except ValueError as exc:
        if "finite" in str(exc):
            raise ValueError(f"command {text!r}: {exc}") from None
        raise ValueError(f"command {text!r} is not VX,VY,WZ (three numbers, e.g. 0.2,0,0.5)") from None


def parse_command_sequence(text: str) -> CommandSequence:
    """'VX,VY,WZ@T VX,VY,WZ@T ...' -> [(T, Command)], the first T 0 and each next one later (s);
    ValueError naming the bad entry."""
    entries = text.split()
    if not entries:
        raise ValueError("empty command sequence: expected VX,VY,WZ@SECONDS entries, e.g. '0.2,0,0@0 0,0,0.8@4'")
    sequence: CommandSequence = []
    for entry in entries:
        command_text, at, time_text = entry.partition("@")
        if not at:
            raise ValueError(f"command sequence entry {entry!r} has no @SECONDS (expected VX,VY,WZ@SECONDS)")
        try:
            start = float(time_text)
        except ValueError:
            raise ValueError(f"command sequence entry {entry!r}: {time_text!r} is not a time in seconds") from None
        if not math.isfinite(start):
            raise ValueError(f"command sequence entry {entry!r}: the time must be finite")
        command = parse_command(command_text)
        if not sequence and start != 0.0:
            raise ValueError(f"command sequence must start at 0 s, its first entry {entry!r} starts at {start:g} s")
        if sequence and start <= sequence[-1][0]:
            raise ValueError(
                f"command sequence out of time order: {entry!r} starts at {start:g} s, "
                f"not after the previous entry's {sequence[-1][0]:g} s"
            )
        sequence.append((start, command))
    return sequence


def command_at(sequence: Sequence[tuple[float, Command]], t: float) -> Command:
    """The command in force at time t (s) of a sequence: the last one started at or before t
    (the first one before its start)."""
    current = sequence[0][1]
    for start, command in sequence:
        if start > t:
            break
        current = command
    return current
