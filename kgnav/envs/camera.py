"""A ray-cast RGB-D + semantic camera over a 2.5-D raster (height and label per cell), numpy only.

The world is a top-down raster: per cell a height (m; 0 is bare floor) and a label id (``-1``: none).
:func:`raycast` renders what a pinhole :class:`~kgnav.graph.semantic_map.Camera` at ``camera_height``
sees from a pose ``(x, y, θ)``: depth (the range along each pixel's ray, metres, ``float32``; ``inf``
where nothing lies within [range_min, range_max]) and a label per pixel (the floor's where a ray meets
the floor).

All pixels of one image column share an azimuth, so the raster is sampled once per column along the
ground (every half cell). A pixel whose ray falls with slope t (metres down per metre along the ground)
meets a cell at distance r when (z_cam − h) / r ≤ t; the first such sample along the column is found
for every pixel of the column at once by a sorted search on the running minimum of (z_cam − h) / r.
The floor is met exactly at r = z_cam / t. Obstacles are as tall as their cell, so a door gap (a cell
of height 0 in a wall) sees through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError
from kgnav.graph.semantic_map import Camera

__all__ = ["Raster", "raycast"]

F32 = NDArray[np.float32]
I16 = NDArray[np.int16]
I64 = NDArray[np.int64]
SPAN = 1e4
"""Offset between columns in the one sorted search (larger than any (z_cam − h) / r, which is clipped)."""


@dataclass(frozen=True)
class Raster:
    """A 2.5-D world: ``height (R, C)`` in metres and ``label (R, C)`` ids; cell (row, col) as the semantic map's.

    Attributes:
        height: Obstacle height per cell (0: floor).
        label: Label id per cell (``-1``: none).
        resolution: Metres per cell.
        origin: World ``(x, y)`` of cell (0, 0)'s corner.
        floor_label: The label of pixels that see the floor.
    """

    height: F32
    label: I16
    resolution: float = 0.05
    origin: tuple[float, float] = (0.0, 0.0)
    floor_label: int = -1

    def __post_init__(self) -> None:
        if self.height.shape != self.label.shape:
            raise ConfigError("raster", f"height {self.height.shape}, label {self.label.shape}", fix="one shape")
        if self.resolution <= 0:
            raise ConfigError("resolution", self.resolution, fix="a positive cell size")

    def cells(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[I64, I64, NDArray[np.bool_]]:
        """The (row, col) of world points (0 outside, for safe indexing) and whether they lie on the raster."""
        col = np.floor((x - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((y - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (row >= 0) & (row < self.height.shape[0]) & (col >= 0) & (col < self.height.shape[1])
        return np.where(inside, row, 0), np.where(inside, col, 0), inside


class Raycaster:
    """:func:`raycast` with the camera's per-pixel geometry computed once."""

    def __init__(self, camera: Camera | None = None, step: float | None = None) -> None:
        self.camera = cam = camera or Camera()
        f = cam.focal
        x = (np.arange(cam.width) + 0.5 - cam.width / 2) / f  # camera-right offset per column
        y = (np.arange(cam.height) + 0.5 - cam.height / 2) / f  # camera-down offset per row
        self.azimuth = -np.arctan(x)  # a column's azimuth relative to the heading (right is clockwise)
        horizontal = np.sqrt(1.0 + x**2)
        self.slope = y[:, None] / horizontal[None, :]  # (H, W): metres down per metre along the ground
        self.stretch = np.sqrt(1.0 + x[None, :] ** 2 + y[:, None] ** 2) / horizontal[None, :]  # range / ground
        self.step = step

    def __call__(self, raster: Raster, pose: tuple[float, float, float]) -> tuple[F32, I16]:
        cam = self.camera
        step = self.step or raster.resolution / 2
        r = (np.arange(math.ceil(cam.range_max / step)) + 0.5) * step  # ground distances of the samples
        x0, y0, theta = pose
        phi = theta + self.azimuth  # (W,)
        px = x0 + np.cos(phi)[:, None] * r[None, :]
        py = y0 + np.sin(phi)[:, None] * r[None, :]
        rr, cc, inside = raster.cells(px, py)
        h = np.where(inside, raster.height[rr, cc], 0.0)  # (W, S)
        g = np.where(h > 0, (cam.camera_height - h) / r[None, :], np.inf)  # the floor is handled exactly
        running = np.minimum.accumulate(np.clip(g, -SPAN / 4, SPAN / 4), axis=1)  # non-increasing along the ray
        w, s = running.shape
        keys = (-running + SPAN * np.arange(w)[:, None]).ravel()  # one sorted array, column by column
        queries = -self.slope + SPAN * np.arange(w)[None, :]  # (H, W)
        first = np.searchsorted(keys, queries.ravel(), side="left").reshape(queries.shape) - s * np.arange(w)
        hit = first < s
        k = np.minimum(first, s - 1)
        cols = np.broadcast_to(np.arange(w)[None, :], k.shape)
        ground = np.where(hit, r[k], np.inf)
        floor = np.where(self.slope > 0, cam.camera_height / np.maximum(self.slope, 1e-12), np.inf)
        on_floor = floor < ground
        ground = np.minimum(ground, floor)
        along = ground * self.stretch
        depth = np.where((along >= cam.range_min) & (along <= cam.range_max), along, np.inf).astype(np.float32)
        hit_label = np.where(inside[cols, k], raster.label[rr[cols, k], cc[cols, k]], -1)
        hit_label = np.where(on_floor, raster.floor_label, hit_label)
        labels = np.where(np.isfinite(depth), hit_label, -1).astype(np.int16)
        return depth, labels


def raycast(raster: Raster, pose: tuple[float, float, float], camera: Camera | None = None) -> tuple[F32, I16]:
    """Depth ``(H, W)`` and labels ``(H, W)`` seen from ``pose``; see the module docstring."""
    return Raycaster(camera)(raster, pose)
