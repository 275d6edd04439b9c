"""The ray-cast camera against analytic cases: a wall, the floor, a door gap; and back into the semantic map."""

from __future__ import annotations

import math

import numpy as np

from kgnav.envs.camera import Raster, raycast
from kgnav.graph.semantic_map import Camera, SemanticMap

RES = 0.05
WALL, FLOOR = 3, 0


def _room(d: float = 3.0, gap: tuple[float, float] | None = None) -> Raster:
    """A 20 m x 20 m raster centred on the origin with a 2.5 m wall across y = d (and an optional gap in x)."""
    n = 400
    height = np.zeros((n, n), np.float32)
    label = np.full((n, n), -1, np.int16)
    row = round((d + 10.0) / RES)
    height[row : row + 4], label[row : row + 4] = 2.5, WALL
    if gap is not None:
        a, b = (round((g + 10.0) / RES) for g in gap)
        height[row : row + 4, a:b], label[row : row + 4, a:b] = 0.0, -1
    return Raster(height, label, RES, (-10.0, -10.0), floor_label=FLOOR)


def _offsets(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    f = cam.focal
    x = (np.arange(cam.width) + 0.5 - cam.width / 2) / f
    y = (np.arange(cam.height) + 0.5 - cam.height / 2) / f
    return np.meshgrid(x, y)


def test_a_wall_at_d_gives_d_over_the_cosine_of_the_rays_offset() -> None:
    cam, d = Camera(), 3.0
    depth, labels = raycast(_room(d), (0.0, 0.0, math.pi / 2), cam)
    x, y = _offsets(cam)
    wall = labels == WALL
    assert wall.sum() > 0.3 * wall.size
    expected = d * np.sqrt(1 + x**2 + y**2)  # d / cos(offset): cos(offset) = 1 / |(x, y, 1)|
    assert np.allclose(depth[wall], expected[wall], atol=0.03 * 1.5)
    assert depth.dtype == np.float32


def test_the_floor_row_is_at_height_over_the_tangent_of_its_elevation() -> None:
    cam = Camera()
    depth, labels = raycast(_room(100.0), (0.0, 0.0, 0.0), cam)  # no wall in range
    x, y = _offsets(cam)
    v = cam.height - 1  # the lowest row: steepest down
    elevation = np.arctan(y[v] / np.sqrt(1 + x[v] ** 2))
    ground = cam.camera_height / np.tan(elevation)
    assert np.allclose(depth[v], ground * np.sqrt(1 + x[v] ** 2 + y[v] ** 2) / np.sqrt(1 + x[v] ** 2), rtol=1e-5)
    assert (labels[v] == FLOOR).all()
    assert np.isinf(depth[: cam.height // 2]).all()  # above the horizon nothing within 5 m
    assert (labels[: cam.height // 2] == -1).all()


def test_a_door_gap_sees_through() -> None:
    cam = Camera()
    closed, _ = raycast(_room(2.0), (0.0, 0.0, math.pi / 2), cam)
    opened, labels = raycast(_room(2.0, gap=(-0.4, 0.4)), (0.0, 0.0, math.pi / 2), cam)
    row, centre = cam.height // 2 - 5, cam.width // 2
    assert np.isclose(closed[row, centre], 2.0, atol=0.06)
    assert not np.isfinite(opened[row, centre]) or opened[row, centre] > 4.0  # through the gap
    assert labels[row, 0] == WALL  # the wall either side is still there


def test_what_the_camera_sees_projects_back_onto_the_wall() -> None:
    cam = Camera()
    raster = _room(3.0)
    depth, labels = raycast(raster, (0.0, 0.0, math.pi / 2), cam)
    top = np.stack([labels, np.full_like(labels, -1), np.full_like(labels, -1)], axis=-1)
    conf = np.zeros((*labels.shape, 3), np.float32)
    conf[..., 0] = np.where(labels >= 0, 0.9, 0.0)
    m = SemanticMap((400, 400), origin=(-10.0, -10.0), camera=cam)
    m.integrate(depth, top, conf, (0.0, 0.0, math.pi / 2))
    rows, _ = np.nonzero(m.labels[..., 0] == WALL)
    assert rows.size > 50 and (np.abs((rows + 0.5) * RES - 10.0 - 3.0) <= 0.1).all()
