"""Perturbations beyond the training distribution (stress tests, spotbench/evaluate/stress.py): one
frozen dataclass, EnvConfig.perturbations, every field off by default, so that the default
environment, its fingerprint and every committed result are what they were.

Each perturbation lives where what it changes lives (DESIGN.md):

- sim/ (bodies, servos, ground), here and in both engines' worlds: the payload, the battery
  voltage and the foot friction override the episode's physics draw (`physics_draw`); the torque
  scale weakens every servo (spotbench.sim.servo.ServoBank.torque_scale); the centre-of-mass shift
  moves the base link's mass centre when a world is built (`base_com_offset`); the rough ground's
  heights scale (`scaled_terrain`); pushes are impulses on the base (`Pushes`, SimWorld.push);
- envs/ (what the policy sees and when, spotbench/envs/delays.py): IMU noise, observation delay,
  stuck readings, action latency.

Random draws of perturbations (push times and directions, stuck readings) come from a generator of
their own, seeded from the episode's seed (PERTURBATION_STREAM), never from the environment's: a
perturbation that is off draws nothing, and one that is on leaves the terrain, physics and noise of
the episode what they would be without it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from spotbench.robot import spec
from spotbench.sim.config import TerrainConfig
from spotbench.sim.randomization import PhysicsDraw
from spotbench.sim.sensors import NoiseConfig

PERTURBATION_STREAM = 0x57E55
"""Mixed with the episode's seed into the perturbations' own generator (module docstring)."""
BASE = -1
"""The base link's key in both engines' link tables (spotbench.sim.engine.SimWorld)."""


@dataclass(frozen=True)
class PerturbationConfig:
    """What the stress suite changes; the defaults change nothing."""

    imu_noise_scale: float = 1.0
    """Multiplies the IMU's standard deviations (white noise and per-episode bias of attitude, gyro
    and accelerometer; NoiseConfig); the contact switches' flip probability is kept."""
    observation_delay: int = 0
    """Control steps between a reading and the policy seeing it (the whole observation)."""
    dropout_probability: float = 0.0
    """Per control step, the chance that the sensor readings (IMU, contacts, joint readings; not
    the gait's own phase clock or the last action) get stuck: RWRL's stuck sensors."""
    dropout_steps: int = 5
    """Control steps a stuck reading holds its last value (5: 100 ms)."""
    action_latency: int = 0
    """Control steps between the policy's action and the servos receiving its joint targets."""
    torque_scale: float = 1.0
    """Every servo's stall torque (hence its current limit and back-EMF) times this."""
    battery_voltage: float | None = None
    """Battery voltage (V) instead of the episode's draw."""
    payload_mass: float = 0.0
    """Mass (kg) added to the body, at the body's mass centre."""
    com_shift: float = 0.0
    """Forward (+x, body frame) shift of the whole robot's centre of mass (m), made by moving the
    base link's mass centre (`base_com_offset`)."""
    foot_friction: float | None = None
    """Every foot's friction coefficient instead of the episode's draw."""
    rough_amplitude_scale: float = 1.0
    """The rough ground's height amplitude times this (TerrainConfig.amplitude)."""
    push_impulse: float = 0.0
    """Lateral impulse (N·s) on the body at random times, alternating sides at random."""
    push_interval: tuple[float, float] = (2.0, 4.0)
    """Seconds between pushes, uniform (the first one too)."""

    def __post_init__(self) -> None:
        for name in ("observation_delay", "action_latency", "dropout_steps"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 0:
                raise ValueError(f"perturbation {name} must be a whole number of control steps >= 0")
        if not 0.0 <= self.dropout_probability <= 1.0:
            raise ValueError(f"dropout_probability must be in [0, 1], got {self.dropout_probability}")
        positive = {"imu_noise_scale": self.imu_noise_scale, "torque_scale": self.torque_scale}
        positive["rough_amplitude_scale"] = self.rough_amplitude_scale
        for name, value in positive.items():
            if not value >= 0.0:
                raise ValueError(f"perturbation {name} must be >= 0, got {value}")
        for name in ("battery_voltage", "foot_friction"):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ValueError(f"perturbation {name} must be positive, got {value}")
        if not (self.payload_mass >= 0.0 and self.push_impulse >= 0.0):
            raise ValueError("payload_mass and push_impulse must be >= 0")
        low, high = self.push_interval
        if not 0.0 < low <= high:
            raise ValueError(f"push_interval must satisfy 0 < low <= high, got {self.push_interval}")

    def changed(self) -> dict[str, object]:
        """The fields that differ from the defaults (empty: the unperturbed environment)."""
        default = PerturbationConfig()
        return {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) != getattr(default, f.name)
        }


def physics_draw(draw: PhysicsDraw, config: PerturbationConfig) -> PhysicsDraw:
    """The episode's physics with the payload, voltage and friction perturbations applied; `draw`
    itself when none is on."""
    if config.payload_mass == 0.0 and config.battery_voltage is None and config.foot_friction is None:
        return draw
    masses = dict(draw.link_masses)
    masses[BASE] += config.payload_mass
    friction = draw.foot_friction
    if config.foot_friction is not None:
        friction = dict.fromkeys(friction, config.foot_friction)
    voltage = draw.battery_voltage if config.battery_voltage is None else config.battery_voltage
    return replace(draw, link_masses=masses, foot_friction=friction, battery_voltage=voltage)


def scaled_noise(noise: NoiseConfig, scale: float) -> NoiseConfig:
    """The IMU's standard deviations times `scale`; `noise` itself at scale 1."""
    if scale == 1.0:
        return noise
    imu = ("attitude", "gyro", "gyro_bias", "accel", "accel_bias")
    return replace(noise, **{name: getattr(noise, name) * scale for name in imu})


def scaled_terrain(terrain: TerrainConfig, scale: float) -> TerrainConfig:
    """The ground with its rough amplitude times `scale`; `terrain` itself at scale 1."""
    return terrain if scale == 1.0 else replace(terrain, amplitude=terrain.amplitude * scale)


def base_com_offset(config: PerturbationConfig) -> np.ndarray:
    """How far (body frame, m) the base link's mass centre moves so that the nominal robot's centre
    of mass moves by com_shift: the base carries BODY_MASS of TOTAL_MASS."""
    return np.array([config.com_shift * spec.TOTAL_MASS / spec.BODY_MASS, 0.0, 0.0])


class Pushes:
    """When the body is pushed: the first push U(push_interval) seconds into the episode, each next
    one U(push_interval) after it, to the left or right at random, all drawn from the
    perturbations' generator."""

    def __init__(self, config: PerturbationConfig) -> None:
        self.impulse = config.push_impulse
        self.interval = config.push_interval
        self._rng = np.random.default_rng(0)
        self._time = 0.0
        self._next = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        self._rng, self._time = rng, 0.0
        self._next = float(rng.uniform(*self.interval))

    def advance(self, dt: float) -> np.ndarray | None:
        """The impulse (world frame, N·s) to apply in the control step starting now, if one is due."""
        due = self._time >= self._next
        self._time += dt
        if not due:
            return None
        self._next += float(self._rng.uniform(*self.interval))
        side = 1.0 if self._rng.random() < 0.5 else -1.0
        return np.array([0.0, side * self.impulse, 0.0])
