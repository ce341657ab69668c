"""Plain configuration of the simulated world, free of PyBullet: configuring an environment
(or reading a run's config) never loads the simulator."""

from __future__ import annotations

from dataclasses import dataclass

from spotbench.scenarios import TERRAINS as TERRAIN_KINDS

ENGINES: tuple[str, ...] = ("pybullet", "mujoco")
"""The physics engines behind the one environment (spotbench.sim.engine): PyBullet, the default, and
MuJoCo, for sim-to-sim transfer and speed."""
DEFAULT_ENGINE = "pybullet"


def check_engine(engine: str) -> str:
    """`engine` if it is one of ENGINES; a ValueError naming it otherwise."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    return engine


def other_engine(engine: str) -> str:
    """The engine a policy trained in `engine` is transferred to (sim2sim, the stress suite's swap)."""
    return next(e for e in ENGINES if e != engine)


@dataclass(frozen=True)
class PhysicsConfig:
    """Physics integration. 1 kHz with 20 solver iterations. PyBullet integrates joint damping
    explicitly; with the servos' armature (spotbench.robot.spec.ServoRating.armature) in the
    joints, dt·lambda_max(M^-1 D) stays below 0.8 at this step over the whole joint-limit box and
    every randomisation extreme (tests/test_sim.py computes it from PyBullet's mass matrix), far
    inside explicit Euler's bound of 2. The convergence test compares the gait at this step and
    at a quarter of it."""

    dt: float = 0.001
    solver_iterations: int = 20

    def __post_init__(self) -> None:
        if not (0.0 < self.dt <= 0.01) or self.solver_iterations < 1:
            raise ValueError(f"physics dt must be in (0, 0.01] s and solver iterations >= 1, got {self}")


@dataclass(frozen=True)
class TerrainConfig:
    """What ground to build.

    Rough defaults: heights uniform in [0, 3 cm] on a 6 cm grid. Neighbouring vertices differ by up
    to 3 cm, close to the gait's 4 cm foot clearance: hard, yet the open-loop gait still makes
    progress over it (its rough-terrain baseline is measured in docs/performance.md#the-open-loop-gait).
    """

    kind: str = "flat"
    amplitude: float = 0.03
    cell_size: float = 0.06
    length: float = 10.0
    """Along x (m); the robot starts 2 m from the rear edge, so 8 m of ground lie ahead."""
    width: float = 3.0

    def __post_init__(self) -> None:
        if self.kind not in TERRAIN_KINDS:
            raise ValueError(f"terrain must be one of {TERRAIN_KINDS}, got {self.kind!r}")
        if not (self.amplitude >= 0.0 and self.cell_size > 0.0 and self.length > 0.0 and self.width > 0.0):
            raise ValueError(f"rough terrain needs amplitude >= 0 and positive sizes, got {self}")
