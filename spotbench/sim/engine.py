"""The one small interface between the environment and a physics engine, and the one place that
picks the engine: `make_world(engine, ...)`.

Each engine is one module of spotbench.sim: PyBullet's world is spotbench.sim.world (the default),
MuJoCo's is spotbench.sim.mujoco_world. Both run the same servo chip (spotbench.sim.servo), the same
randomization draws (spotbench.sim.randomization), the same ground heights
(spotbench.sim.heightfield) and report the same RobotState (spotbench.sim.state); the environment
above sees only `SimWorld`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from spotbench.sim.config import PhysicsConfig, TerrainConfig, check_engine
from spotbench.sim.perturbations import PerturbationConfig
from spotbench.sim.randomization import PhysicsDraw
from spotbench.sim.servo import ServoBank
from spotbench.sim.state import RobotState

MUJOCO_MISSING = (
    "the MuJoCo engine needs the mujoco package, part of the extra [sim]: "
    "pip install 'spotbench[sim]' (from a checkout: pip install -c constraints.txt '.[sim]')"
)


class Ground(Protocol):
    def regenerate(self, rng: np.random.Generator) -> None: ...
    def height_at(self, x: float, y: float) -> float: ...


class SimWorld(Protocol):
    """What the environment uses of a world, whatever engine runs it."""

    engine: str
    physics: PhysicsConfig
    terrain: Ground
    servos: ServoBank
    nominal_masses: dict[int, float]
    """Link key -> nominal mass (kg). Keys follow the URDF: -1 the base, then each joint's child
    link in the URDF's order (PyBullet's link indices), in every engine."""
    foot_links: list[int]
    links: list[int]
    physics_time: float
    """Wall-clock seconds spent inside the engine's own step (the physics share's numerator)."""
    chip_time: float
    """Wall-clock seconds of the world's step loop outside the engine's step: the servo chip's
    updates (reading the joints, the chip's loop, spotbench.sim.servo, the same code in every
    engine) and handing its drive to the engine."""

    @property
    def last_torque(self) -> np.ndarray: ...
    def apply_physics(self, draw: PhysicsDraw) -> None: ...
    def reset_robot(self, position: np.ndarray, orientation: np.ndarray, joint_angles: np.ndarray) -> None: ...
    def state(self) -> RobotState: ...
    def foot_positions(self) -> np.ndarray: ...
    def command(self, joint_targets: np.ndarray) -> None: ...
    def push(self, impulse: np.ndarray) -> None:
        """An impulse (N·s, world frame) on the body's mass centre during the next physics step."""

    def step(self, substeps: int) -> float: ...
    def render(self, mode: str, target: list[float]) -> np.ndarray | None: ...
    def close(self) -> None: ...


def make_world(
    engine: str,
    terrain: TerrainConfig,
    physics: PhysicsConfig,
    gui: bool = False,
    perturbations: PerturbationConfig | None = None,
) -> SimWorld:
    """A world of `engine` ("pybullet" or "mujoco"), with the perturbations that shape its bodies and
    servos (torque scale, centre-of-mass shift; spotbench.sim.perturbations). Without the mujoco
    package, asking for MuJoCo raises ModuleNotFoundError with one line naming the extra."""
    check_engine(engine)
    if engine == "mujoco":
        try:
            import mujoco  # noqa: F401
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(MUJOCO_MISSING, name="mujoco") from exc
        from spotbench.sim.mujoco_world import MujocoWorld

        return MujocoWorld(terrain, physics, gui=gui, perturbations=perturbations)
    from spotbench.sim.world import World

    return World(terrain, physics, gui=gui, perturbations=perturbations)
