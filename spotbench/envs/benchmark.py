"""Throughput of the environment, and the share of it that is physics.

The denominator is honest by construction: the world times every call into its engine's step
(World.physics_time: PyBullet's stepSimulation, MuJoCo's mj_step and the mj_forward that reads its
state), so the physics share is measured inside the very environment, on the very trajectory, with
nothing replayed. The servo chip's updates are timed the same way (World.chip_time); the rest of
the wall time is the environment's Python: sensors, gait, IK, reward, resets.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from spotbench.envs.spot_env import SpotMicroEnv


@dataclass(frozen=True)
class Throughput:
    terrain: str
    env_steps_per_s: float
    physics_share: float
    """Fraction of the env's wall time spent inside the engine's step."""
    chip_share: float
    """Fraction spent in the servo chip's updates (the same Python in every engine) and in handing
    its drive to the engine; the rest, 1 - physics_share - chip_share, is the environment's own
    Python and its reads of the engine's state: gait, IK, sensors, reward, contacts, resets."""
    control_dt: float
    engine: str = "pybullet"

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.env_steps_per_s * self.control_dt

    @property
    def physics_limit_steps_per_s(self) -> float:
        """Env steps/s if the Python layer cost nothing."""
        return self.env_steps_per_s / self.physics_share

    def as_dict(self) -> dict:
        return {
            **asdict(self),
            "real_time_factor": self.real_time_factor,
            "physics_limit_steps_per_s": self.physics_limit_steps_per_s,
        }


def measure(terrain: str, steps: int = 3000, seed: int = 0, engine: str = "pybullet") -> Throughput:
    """Env steps/s of the open-loop gait with randomization on, resets included, and the share of
    that time spent inside the physics engine's step."""
    env = SpotMicroEnv(terrain=terrain, randomize=True, engine=engine)
    try:
        action = np.zeros(env.action_space.shape)
        env.reset(seed=seed)
        env.world.physics_time = env.world.chip_time = 0.0
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        wall = time.perf_counter() - t0
        world = env.world
        return Throughput(terrain, steps / wall, world.physics_time / wall, world.chip_time / wall, env.dt, engine)
    finally:
        env.close()
