"""Throughput of the environment against the physics it wraps.

The physics limit is measured on the very trajectory the environment produced. The environment
runs the open-loop gait (randomisation on, resets included) while its world logs the torques it
applies; a second, identical world (same seed: same terrain and physics draw) replays each chunk
of those torques right after it was produced, with nothing but `setJointMotorControlArray` +
`stepSimulation` per physics step. The replay visits the same contact states, so the two rates
differ only by what the Python layer (servo chip, sensors, gait, IK, reward) costs. Timing the
two in alternating chunks makes them share the machine's state (clock, cache, other load).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import pybullet as pb

from spotbench.envs.spot_env import SpotMicroEnv


@dataclass(frozen=True)
class Throughput:
    terrain: str
    env_steps_per_s: float
    physics_steps_per_s: float
    substeps: int

    @property
    def physics_limit_steps_per_s(self) -> float:
        """Control steps per second if the physics were the only cost."""
        return self.physics_steps_per_s / self.substeps

    @property
    def ratio(self) -> float:
        return self.env_steps_per_s / self.physics_limit_steps_per_s

    def as_dict(self) -> dict:
        return {**asdict(self), "physics_limit_steps_per_s": self.physics_limit_steps_per_s, "ratio": self.ratio}


def measure(terrain: str, steps: int = 3000, seed: int = 0, chunk: int = 100) -> Throughput:
    """Env steps/s and replayed physics steps/s of the same trajectory, timed in alternation."""
    env = SpotMicroEnv(terrain=terrain, randomize=True)
    replay = SpotMicroEnv(terrain=terrain, randomize=True)
    try:
        action = np.zeros(env.action_space.shape)
        env.reset(seed=seed)
        replay.reset(seed=seed)
        w = replay.world
        c, robot, joints, mode = w.client, w.robot, w.joint_ids, pb.TORQUE_CONTROL
        env_time = physics_time = 0.0
        physics_steps = 0
        done = 0
        while done < steps:
            log: list[list[float]] = []
            env.world.torque_log = log
            t0 = time.perf_counter()
            n = 0
            ended = False
            while n < chunk and not ended:
                _, _, terminated, truncated, _ = env.step(action)
                n += 1
                ended = terminated or truncated
            env_time += time.perf_counter() - t0
            env.world.torque_log = None
            t0 = time.perf_counter()
            for tau in log:
                pb.setJointMotorControlArray(robot, joints, mode, forces=tau, physicsClientId=c)
                pb.stepSimulation(physicsClientId=c)
            physics_time += time.perf_counter() - t0
            physics_steps += len(log)
            done += n
            if ended:  # resets are part of the env's cost; the replay world follows untimed
                t0 = time.perf_counter()
                env.reset()
                env_time += time.perf_counter() - t0
                replay.reset()
        return Throughput(terrain, done / env_time, physics_steps / physics_time, env.config.substeps)
    finally:
        env.close()
        replay.close()
