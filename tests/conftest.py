"""Shared fixtures: real PyBullet worlds and environments, no mocks."""

from __future__ import annotations

import numpy as np
import pytest

from spotbench.sim.config import PhysicsConfig, TerrainConfig
from spotbench.sim.world import World


@pytest.fixture
def world_factory():
    """Build worlds and close them after the test."""
    made: list[World] = []

    def make(kind: str = "flat") -> World:
        world = World(TerrainConfig(kind=kind), PhysicsConfig())
        made.append(world)
        return world

    yield make
    for world in made:
        world.close()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


TINY_RUNS = {
    "ars": ({"n_delta": 4, "n_top": 2}, 800),
    "ppo": ({"rollout_length": 512, "batch_size": 128}, 1024),
}
"""Trained runs of seconds each (flat-contact, 50-step episodes): real policies that do something."""


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory) -> dict[str, tuple]:
    """Per algorithm in TINY_RUNS: (finished run directory, its pickle-free export)."""
    from spotbench.train.export import export_run
    from spotbench.train.runner import train

    root = tmp_path_factory.mktemp("tiny-runs")
    out = {}
    for algo, (overrides, steps) in TINY_RUNS.items():
        run = train(
            algo,
            "flat-contact",
            0,
            steps,
            root / algo,
            workers=1,
            eval_every=steps,
            eval_episodes=1,
            horizon=50,
            hyperparams=overrides,
            progress=False,
        )
        out[algo] = (run, export_run(run, root / f"{algo}-export"))
    return out
