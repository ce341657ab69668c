"""Domain randomisation (paper section 3.6), drawn at every reset from the environment's seeded
generator and written into PyBullet and the servo model.

Each parameter acts on the simulation, and tests read it back from PyBullet: the closest prior
implementation drew friction, voltage and damping and then never applied them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class RandomizationConfig:
    """Ranges of the paper: every link mass +-20 %, battery U(7.0, 8.4) V, motor viscous damping
    U(0, 0.01) N·m·s/rad, foot friction U(0.8, 1.5)."""

    mass_scale: tuple[float, float] = (0.8, 1.2)
    battery_voltage: tuple[float, float] = (7.0, 8.4)
    motor_damping: tuple[float, float] = (0.0, 0.01)
    foot_friction: tuple[float, float] = (0.8, 1.5)

    def __post_init__(self) -> None:
        for name in ("mass_scale", "battery_voltage", "motor_damping", "foot_friction"):
            low, high = getattr(self, name)
            if not (0.0 <= low <= high):
                raise ValueError(f"randomization range {name}={getattr(self, name)} must satisfy 0 <= low <= high")
        if self.battery_voltage[0] <= 0 or self.mass_scale[0] <= 0:
            raise ValueError("battery voltage and mass scale must be positive")


@dataclass
class PhysicsDraw:
    """One episode's physical parameters (what `physics_params()` reports)."""

    link_masses: dict[int, float]
    foot_friction: dict[int, float]
    battery_voltage: float
    motor_damping: float
    inertia_scale: dict[int, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "link_masses": dict(self.link_masses),
            "foot_friction": dict(self.foot_friction),
            "battery_voltage": self.battery_voltage,
            "motor_damping": self.motor_damping,
        }


def nominal_draw(
    nominal_masses: dict[int, float], foot_links: list[int], voltage: float, friction: float
) -> PhysicsDraw:
    """The unrandomised robot: nominal masses, a fixed voltage and friction, no damping."""
    return PhysicsDraw(
        link_masses=dict(nominal_masses),
        foot_friction={link: friction for link in foot_links},
        battery_voltage=voltage,
        motor_damping=0.0,
        inertia_scale={link: 1.0 for link in nominal_masses},
    )


def draw(
    config: RandomizationConfig, rng: np.random.Generator, nominal_masses: dict[int, float], foot_links: list[int]
) -> PhysicsDraw:
    """Draw one episode's parameters: each link's mass scaled independently (inertia with it)."""
    scales = {link: float(rng.uniform(*config.mass_scale)) for link in nominal_masses}
    return PhysicsDraw(
        link_masses={link: nominal_masses[link] * s for link, s in scales.items()},
        foot_friction={link: float(rng.uniform(*config.foot_friction)) for link in foot_links},
        battery_voltage=float(rng.uniform(*config.battery_voltage)),
        motor_damping=float(rng.uniform(*config.motor_damping)),
        inertia_scale=scales,
    )
