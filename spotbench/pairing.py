"""The paired difference behind the project's verdicts against the open-loop gait ("learns" and,
for a steering policy, "tracks": DESIGN.md): a policy and the gait met the same seeds (ground,
physics draw, sensor noise), so their difference is taken seed by seed. Pure numpy, at the bottom
so that the report (which loads neither PyBullet nor torch) and spotbench.evaluate share it."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def paired_difference(values: ArrayLike, reference: ArrayLike) -> tuple[float, float]:
    """Mean over seeds of values minus reference, paired seed by seed, and its standard error
    (sample std / sqrt(n); infinite for one seed, so that nothing is called learned on one)."""
    diff = np.asarray(values, dtype=float) - np.asarray(reference, dtype=float)
    se = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("inf")
    return float(diff.mean()), se
