"""PyBullet's ground: a flat plane, or a rough height field whose heights (spotbench.sim.heightfield,
engine-free) are drawn anew at every reset from the environment's generator.

The rough ground's shape is created once and its heights replaced in place at each reset
(PyBullet's `replaceHeightfieldIndex`), so hundreds of resets never grow memory.
"""

from __future__ import annotations

import numpy as np

from spotbench.sim.bullet import pb
from spotbench.sim.config import TerrainConfig
from spotbench.sim.heightfield import HeightGrid

GROUND_FRICTION = 1.0
"""The ground's lateral friction. PyBullet multiplies the two bodies' coefficients, so with 1.0 the
foot's (randomised) coefficient is the contact's coefficient."""


class Terrain(HeightGrid):
    """The ground body in one PyBullet client."""

    def __init__(self, client: int, config: TerrainConfig) -> None:
        super().__init__(config)
        self.client = client
        self._shape = -1
        if config.kind == "flat":
            shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
            self.body = pb.createMultiBody(0, shape, physicsClientId=client)
        else:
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
            numHeightfieldRows=self.rows,
            numHeightfieldColumns=self.cols,
            replaceHeightfieldIndex=replace,
            physicsClientId=self.client,
        )

    def _place(self) -> None:
        # Place the field so that stored heights are world heights and its rear edge is at START_X.
        centre_z = 0.5 * self.config.amplitude
        centre_x = self.START_X + 0.5 * (self.rows - 1) * self.config.cell_size
        pb.resetBasePositionAndOrientation(
            self.body, [centre_x, 0.0, centre_z], [0, 0, 0, 1], physicsClientId=self.client
        )

    def regenerate(self, rng: np.random.Generator) -> None:
        """New random heights (rough ground only; a flat ground stays flat)."""
        if self.draw(rng):
            self._height_field(self.heights, replace=self._shape)
            self._place()
