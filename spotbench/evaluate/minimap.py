"""A top-down map drawn into a GIF's frames: the path the command asked for and the path walked,
so that a GIF of a steered robot shows where it was told to go (`spotbench walk --command`).

PyBullet's off-screen renderer draws no debug lines, so the map is drawn into the image itself,
with numpy: an inset in the frame's top-right corner, one scale for the whole episode (both
paths' extent, with a margin), the commanded path in grey, the walked path in orange up to the
frame's instant, the robot a dot with a heading tick. Written by hand because it is a few dozen
lines of rasterization, where a plotting library per frame would cost more than the rendering.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from spotbench.gait.command import CommandSequence
from spotbench.steering import commanded_pose

INSET = 0.36
"""The map's side as a fraction of the frame's height."""
MARGIN_M = 0.15
"""Metres around the paths' extent."""
BACKGROUND = np.array([250, 250, 250], dtype=np.uint8)
BORDER = np.array([90, 90, 90], dtype=np.uint8)
COMMANDED = np.array([150, 150, 150], dtype=np.uint8)
WALKED = np.array([230, 110, 20], dtype=np.uint8)
ROBOT = np.array([20, 20, 20], dtype=np.uint8)


class Minimap:
    """The map of one episode: both whole paths fix its scale; `draw` paints it into a frame."""

    def __init__(self, commanded: Sequence[Sequence[float]], walked: Sequence[Sequence[float]], frame_height: int):
        self.commanded = np.asarray(commanded, dtype=float)[:, :2]
        self.walked = np.asarray(walked, dtype=float)
        points = np.vstack([self.commanded, self.walked[:, :2]])
        low, high = points.min(axis=0) - MARGIN_M, points.max(axis=0) + MARGIN_M
        self.centre = 0.5 * (low + high)
        self.size = max(int(INSET * frame_height), 24)
        self.metres = float(max(high - low))
        """Metres across the map (the larger extent, so that x and y share one scale)."""

    def _pixels(self, xy: np.ndarray) -> np.ndarray:
        """(row, column) of world points: +x to the right, +y up."""
        scale = (self.size - 1) / self.metres
        col = (xy[:, 0] - self.centre[0]) * scale + 0.5 * (self.size - 1)
        row = 0.5 * (self.size - 1) - (xy[:, 1] - self.centre[1]) * scale
        return np.stack([row, col], axis=1)

    def _polyline(self, image: np.ndarray, xy: np.ndarray, color: np.ndarray) -> None:
        if len(xy) == 0:
            return
        pixels = self._pixels(xy)
        if len(pixels) > 1:
            steps = np.maximum(2, np.ceil(np.abs(np.diff(pixels, axis=0)).max(axis=1)).astype(int) + 1)
            pixels = np.vstack([np.linspace(a, b, n) for a, b, n in zip(pixels[:-1], pixels[1:], steps)])
        for dr in (0, 1):
            for dc in (0, 1):
                r = np.clip(np.rint(pixels[:, 0]).astype(int) + dr, 0, self.size - 1)
                c = np.clip(np.rint(pixels[:, 1]).astype(int) + dc, 0, self.size - 1)
                image[r, c] = color

    def draw(self, frame: np.ndarray, upto: int) -> np.ndarray:
        """The frame with the map in its top-right corner, the walked path up to point `upto`."""
        image = np.empty((self.size, self.size, 3), dtype=np.uint8)
        image[:] = BACKGROUND
        image[[0, -1], :] = BORDER
        image[:, [0, -1]] = BORDER
        self._polyline(image, self.commanded, COMMANDED)
        upto = min(max(upto, 0), len(self.walked) - 1)
        self._polyline(image, self.walked[: upto + 1, :2], WALKED)
        x, y, yaw = self.walked[upto, :3]
        tick = np.array([[x, y], [x + 0.06 * self.metres * math.cos(yaw), y + 0.06 * self.metres * math.sin(yaw)]])
        self._polyline(image, tick, ROBOT)
        out = np.array(frame[..., :3], dtype=np.uint8, copy=True)
        size = min(self.size, out.shape[0], out.shape[1])
        out[:size, -size:] = image[:size, :size]
        return out


def commanded_path(schedule: CommandSequence, steps: int, dt: float) -> np.ndarray:
    """(steps + 1, 3) poses x, y, yaw that a timed command sequence asks for, from the spawn pose
    at the origin, one per control step: each command held from its start (rounded to a step, as
    the walk applies it) until the next."""
    starts = {int(round(t / dt)): command for t, command in schedule}
    pose, command = np.zeros(3), schedule[0][1]
    poses = [pose]
    for k in range(steps):
        command = starts.get(k, command)
        pose = commanded_pose(command, dt, pose)
        poses.append(pose)
    return np.array(poses)


def with_paths(
    frames: Sequence[np.ndarray],
    schedule: CommandSequence,
    walked: Sequence[Sequence[float]],
    dt: float,
    stride: int = 2,
) -> list[np.ndarray]:
    """The GIF's frames (one per `stride` control steps, each taken before its step, as
    spotbench.evaluate.watch films them) with the map of the episode: the commanded path and the
    walked one (a pose per control step, the spawn first) up to each frame's instant."""
    walked = np.asarray(walked, dtype=float)
    steps = len(walked) - 1
    minimap = Minimap(commanded_path(schedule, steps, dt), walked, frames[0].shape[0])
    return [minimap.draw(frame, min(i * stride, steps)) for i, frame in enumerate(frames)]
