"""How the IMU chip sits on the body: which body axis each of the chip's X, Y and Z axes points
along, so that its readings can be turned into the body frame the policy was trained in (x
forward, y left, z up).

Written as three signed body axes, one per chip axis: "x,y,z" (the default) is a chip whose X
arrow points forward, Y left and Z up; "-x,-y,z" is the same board turned half way round; "x,-y,-z"
is it mounted upside down (flipped about the forward axis); "y,-x,z" is it turned a quarter to the
right (chip X pointing left). A chip's axes are right-handed, so a mirror image is refused.
"""

from __future__ import annotations

import numpy as np

from spotbench.errors import UsageError

AXES = {"x": 0, "y": 1, "z": 2}
DEFAULT_MOUNT = "x,y,z"


def parse_mount(text: str) -> np.ndarray:
    """The (3, 3) rotation chip frame -> body frame for a mounting such as "x,-y,-z": column i
    is the body direction of chip axis i."""
    words = [w.strip().lower() for w in text.split(",")]
    rotation = np.zeros((3, 3))
    for column, word in enumerate(words):
        sign = -1.0 if word.startswith("-") else 1.0
        axis = AXES.get(word.lstrip("+-"))
        if axis is None or len(words) != 3 or len(word.lstrip("+-")) != 1 or word.count("-") + word.count("+") > 1:
            raise UsageError(
                f"--mount {text!r}: expected three signed body axes for the chip's X, Y and Z, e.g. x,y,z or x,-y,-z"
            )
        rotation[axis, column] = sign
    if sorted(np.abs(rotation).argmax(axis=0).tolist()) != [0, 1, 2]:
        raise UsageError(f"--mount {text!r}: each body axis must appear once")
    if np.linalg.det(rotation) < 0:
        raise UsageError(f"--mount {text!r} is a mirror image, which no chip's right-handed axes can be: flip one sign")
    return rotation
