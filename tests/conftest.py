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
