"""Ground models: a flat plane, and a rough height field whose heights are drawn anew at every
reset from the environment's generator.

The rough ground's shape is created once and its heights replaced in place at each reset
(PyBullet's `replaceHeightfieldIndex`), so hundreds of resets never grow memory.
"""

from __future__ import annotations

import numpy as np

from spotbench.sim.bullet import pb
from spotbench.sim.config import TerrainConfig

GROUND_FRICTION = 1.0
"""The ground's lateral friction. PyBullet multiplies the two bodies' coefficients, so with 1.0 the
foot's (randomised) coefficient is the contact's coefficient."""


class Terrain:
    """The ground body in one PyBullet client."""

    START_X = -2.0
    """x of the rough field's rear edge relative to the robot's start at the origin."""

    def __init__(self, client: int, config: TerrainConfig) -> None:
        self.client = client
        self.config = config
        self._rows = max(2, int(round(config.length / config.cell_size)) + 1)
        self._cols = max(2, int(round(config.width / config.cell_size)) + 1)
        self._shape = -1
        self.heights = np.zeros((self._cols, self._rows))
        if config.kind == "flat":
            shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
            self.body = pb.createMultiBody(0, shape, physicsClientId=client)
        else:
            self._pin_range(self.heights)
            self._shape = self._height_field(self.heights, replace=-1)
            self.body = pb.createMultiBody(0, self._shape, physicsClientId=client)
            self._place()
        pb.changeDynamics(self.body, -1, lateralFriction=GROUND_FRICTION, physicsClientId=client)

    def _height_field(self, heights: np.ndarray, replace: int) -> int:
        cell = self.config.cell_size
        return pb.createCollisionShape(
            pb.GEOM_HEIGHTFIELD,
            meshScale=[cell, cell, 1.0],
            heightfieldData=heights.reshape(-1).tolist(),
            numHeightfieldRows=self._rows,
            numHeightfieldColumns=self._cols,
            replaceHeightfieldIndex=replace,
            physicsClientId=self.client,
        )

    def _pin_range(self, heights: np.ndarray) -> None:
        # PyBullet centres a height field vertically at the middle of its height range, and keeps
        # the range of the first data when heights are replaced. Pinning two far corners to 0 and
        # to the amplitude keeps that range, hence the vertical offset, the same for every draw.
        heights[0, 0] = 0.0
        heights[-1, -1] = self.config.amplitude

    def _place(self) -> None:
        # Place the field so that stored heights are world heights and its rear edge is at START_X.
        centre_z = 0.5 * self.config.amplitude
        centre_x = self.START_X + 0.5 * (self._rows - 1) * self.config.cell_size
        pb.resetBasePositionAndOrientation(
            self.body, [centre_x, 0.0, centre_z], [0, 0, 0, 1], physicsClientId=self.client
        )

    def regenerate(self, rng: np.random.Generator) -> None:
        """New random heights (rough ground only; a flat ground stays flat)."""
        if self.config.kind == "flat":
            return
        self.heights = rng.uniform(0.0, self.config.amplitude, size=(self._cols, self._rows))
        self._pin_range(self.heights)
        self._height_field(self.heights, replace=self._shape)
        self._place()

    def height_at(self, x: float, y: float) -> float:
        """Ground height under (x, y): the highest grid vertex of the surrounding cell, a safe
        bound for spawning and for fall detection."""
        if self.config.kind == "flat":
            return 0.0
        cell = self.config.cell_size
        i = int(np.clip((x - self.START_X) / cell, 0, self._rows - 2))
        j = int(np.clip(y / cell + 0.5 * (self._cols - 1), 0, self._cols - 2))
        return float(self.heights[j : j + 2, i : i + 2].max())
