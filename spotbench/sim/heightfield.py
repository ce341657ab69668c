"""The ground's heights, engine-free: the rough ground's grid, drawn anew at every reset from the
environment's generator, and the height under a point. Each engine's terrain (PyBullet's
spotbench.sim.terrain, MuJoCo's spotbench.sim.mujoco_world) builds its collision shape from
these very numbers, so that one seed gives the same ground in both."""

from __future__ import annotations

import numpy as np

from spotbench.sim.config import TerrainConfig

START_X = -2.0
"""x of the rough field's rear edge relative to the robot's start at the origin."""


def grid_shape(config: TerrainConfig) -> tuple[int, int]:
    """(rows along x, cols along y) of the grid's vertices."""
    rows = max(2, int(round(config.length / config.cell_size)) + 1)
    return rows, max(2, int(round(config.width / config.cell_size)) + 1)


def field_extent(config: TerrainConfig) -> tuple[float, float, float]:
    """Where the rough field lies: (rear edge x, front edge x, half width), the robot starting at
    the origin."""
    rows, cols = grid_shape(config)
    return START_X, START_X + (rows - 1) * config.cell_size, 0.5 * (cols - 1) * config.cell_size


class HeightGrid:
    """Heights (cols along y, rows along x) on a square grid of `config.cell_size`, the rear edge
    at START_X and centred on y = 0. A flat ground has none (all zero, never redrawn)."""

    START_X = START_X

    def __init__(self, config: TerrainConfig) -> None:
        self.config = config
        self._rows, self._cols = grid_shape(config)
        self.heights = np.zeros((self._cols, self._rows))
        if config.kind != "flat":
            self._pin_range(self.heights)

    @property
    def rows(self) -> int:
        """Grid vertices along x."""
        return self._rows

    @property
    def cols(self) -> int:
        """Grid vertices along y."""
        return self._cols

    def _pin_range(self, heights: np.ndarray) -> None:
        # PyBullet centres a height field vertically at the middle of its height range, and keeps
        # the range of the first data when heights are replaced. Pinning two far corners to 0 and
        # to the amplitude keeps that range, hence the vertical offset, the same for every draw.
        heights[0, 0] = 0.0
        heights[-1, -1] = self.config.amplitude

    def draw(self, rng: np.random.Generator) -> bool:
        """New random heights (rough ground only); whether anything changed."""
        if self.config.kind == "flat":
            return False
        self.heights = rng.uniform(0.0, self.config.amplitude, size=(self._cols, self._rows))
        self._pin_range(self.heights)
        return True

    def height_at(self, x: float, y: float) -> float:
        """Ground height under (x, y): the highest grid vertex of the surrounding cell, a safe
        bound for spawning and for fall detection."""
        if self.config.kind == "flat":
            return 0.0
        cell = self.config.cell_size
        i = int(np.clip((x - self.START_X) / cell, 0, self._rows - 2))
        j = int(np.clip(y / cell + 0.5 * (self._cols - 1), 0, self._cols - 2))
        return float(self.heights[j : j + 2, i : i + 2].max())
