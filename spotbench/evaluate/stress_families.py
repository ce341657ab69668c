"""The stress suite's perturbation families and levels (spotbench/evaluate/stress.py has the why
of each): the one list, in a module light enough for the report to read (no simulator import)."""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from spotbench.envs.config import EnvConfig
from spotbench.errors import UsageError
from spotbench.sim.config import other_engine

RESULT_FILE = "stress.json"
"""Where a run keeps its results: RUN/eval/stress.json, beside eval/sim2sim.json."""
NOMINAL = "nominal"
ROUGH = "rough_ground"
"""The family that changes the terrain kind as well as the amplitude (flat-trained policies)."""
ENGINE = "engine"
STRESS_COMMANDS = ("forward-fast", "left", "turn-left", "arc-right")
"""The named commands (spotbench.steering.TRACKING_COMMANDS) a steering policy is stressed on, each
held for an episode: one along each axis (the fastest forward, which weak servos and a low battery
limit first; sideways; turning in place) and one arc that combines them, turning the other way."""


@dataclass(frozen=True)
class Family:
    """One perturbation family: which EnvConfig.perturbations field it sets (or ROUGH, ENGINE), at
    which levels, and the level that means "as in training" (its curve's first point)."""

    name: str
    group: str
    label: str
    field: str
    levels: tuple[float, ...]
    nominal: float

    def nominal_on(self, terrain: str) -> float:
        """The nominal level for a policy trained on `terrain` (flat ground is 0x rough amplitude)."""
        return 0.0 if self.field == ROUGH and terrain == "flat" else self.nominal

    def levels_on(self, terrain: str) -> tuple[float, ...]:
        """The levels a policy trained on `terrain` is stressed at (the rough ground's start above its own)."""
        if self.field == ROUGH:
            return tuple(v for v in self.levels if v > self.nominal_on(terrain))
        return self.levels

    def config(self, base: EnvConfig, level: float) -> EnvConfig:
        """The environment of `base` at `level` of this family."""
        if self.field == ENGINE:
            return replace(base, engine=other_engine(base.engine))
        if self.field == ROUGH:
            terrain = replace(base.terrain, kind="rough")
            return replace(
                base, terrain=terrain, perturbations=replace(base.perturbations, rough_amplitude_scale=level)
            )
        steps = self.field in ("observation_delay", "action_latency")  # whole control steps
        changes: dict[str, Any] = {self.field: int(level) if steps else level}
        return replace(base, perturbations=replace(base.perturbations, **changes))


FAMILIES: tuple[Family, ...] = (
    Family("imu_noise", "sensing", "IMU noise (x configured std)", "imu_noise_scale", (2.0, 4.0, 8.0), 1.0),
    Family("observation_delay", "sensing", "observation delay (control steps)", "observation_delay", (1, 2, 3), 0),
    Family(
        "stuck_readings",
        "sensing",
        "stuck readings (chance per step of a 100 ms hold)",
        "dropout_probability",
        (0.02, 0.05, 0.1),
        0.0,
    ),
    Family("action_latency", "actuation", "action latency (control steps)", "action_latency", (1, 2, 3), 0),
    Family("servo_torque", "actuation", "servo torque (share of datasheet)", "torque_scale", (0.8, 0.6, 0.4), 1.0),
    Family("battery", "actuation", "battery voltage (V; training 7.0-8.4)", "battery_voltage", (6.6, 6.2, 5.8), 7.0),
    Family("payload", "body", "payload on the body (kg)", "payload_mass", (0.25, 0.5, 0.75), 0.0),
    Family("com_shift", "body", "centre-of-mass shift forward (m)", "com_shift", (-0.02, -0.01, 0.01, 0.02), 0.0),
    Family("friction", "ground", "foot friction (training 0.8-1.5)", "foot_friction", (0.6, 0.45, 0.3), 0.8),
    Family("rough_ground", "ground", "rough ground (x 3 cm amplitude; 0 = flat)", ROUGH, (1.0, 1.5, 2.0, 2.5), 1.0),
    Family("pushes", "pushes", "lateral push every 2-4 s (N·s)", "push_impulse", (0.5, 1.0, 1.5, 2.0), 0.0),
    Family("engine", "engine", "physics engine swapped (0 own, 1 other)", ENGINE, (1.0,), 0.0),
)
FAMILY = {f.name: f for f in FAMILIES}
GROUPS: tuple[str, ...] = tuple(dict.fromkeys(f.group for f in FAMILIES))


def choose_families(names: Sequence[str] | None) -> list[Family]:
    """The families named (or groups of them: 'sensing'), all by default; the engine swap only where
    MuJoCo is installed. A UsageError naming an unknown one."""
    chosen: list[Family] = []
    for name in names or [f.name for f in FAMILIES]:
        found = [f for f in FAMILIES if name in (f.name, f.group)]
        if not found:
            choices = ", ".join([*GROUPS, *(f.name for f in FAMILIES if f.name not in GROUPS)])
            raise UsageError(f"unknown stress family {name!r}: choose from {choices}")
        chosen += [f for f in found if f not in chosen]
    if importlib.util.find_spec("mujoco") is None:
        chosen = [f for f in chosen if f.field != ENGINE]
    return chosen
