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


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory) -> dict[str, tuple]:
    """ARS and PPO: (finished tiny run directory, its pickle-free export)."""
    from spotbench.train.export import export_run
    from spotbench.train.tiny import train_tiny

    root = tmp_path_factory.mktemp("tiny-runs")
    out = {}
    for algo in ("ars", "ppo"):
        run = train_tiny(algo, root / algo)
        out[algo] = (run, export_run(run, root / f"{algo}-export"))
    return out


@pytest.fixture
def one_run_study(tiny_runs, tmp_path):
    """A verdict-preset study of ARS alone, one seed, as a shareable study keeps it: its
    flat-contact run finished (the tiny ARS run's config, status, curve and export; no pickle),
    its rough-no-contact run not."""
    import json
    import shutil

    from spotbench.study.layout import run_dir
    from spotbench.study.spec import make_spec

    run, export = tiny_runs["ars"]
    study = tmp_path / "study"
    study.mkdir()
    (study / "study.json").write_text(json.dumps(make_spec("verdict", algos=("ars",), seeds=1, horizon=50).as_dict()))
    kept = run_dir(study, "ars", "flat-contact", 0)
    kept.mkdir(parents=True)
    for name in ("config.json", "status.json", "learning_curve.csv"):
        shutil.copy(run / name, kept / name)
    shutil.copytree(export, kept / "export")
    run_dir(study, "ars", "rough-no-contact", 0).mkdir(parents=True)
    return study
