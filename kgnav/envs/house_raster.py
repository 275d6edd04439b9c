"""A procedural house as a 2.5-D raster (height, label, free space, doors) and geodesic distance fields.

:func:`house_raster` draws a :class:`~kgnav.envs.scene.Scene` of the house generator at 0.05 m: every
room's outline is a wall (``WALL_HEIGHT`` high, ``WALL_THICKNESS`` thick) with a ``DOOR_WIDTH`` gap
at each door; outside the rooms is void (not free); every object is an axis-aligned box: the
box as the house generator stood it (:mod:`kgnav.envs.house_layout`: its footprint, its top at its
centre's height plus half its own; an object on another one is a column to its top, the 2.5-D reading);
an object without a size (a scene from elsewhere) gets its class's size from the shipped
``knowledge/object_sizes.csv`` (or :data:`DEFAULT_SIZE`, counted in ``HouseRaster.unsized``) standing on
the floor. Free space is floor farther than the robot's radius (0.18 m) from any obstacle or void.
Label ids: 0 floor, 1 wall, 2 + k the k-th class of ``HouseRaster.classes``; a cell shows the tallest
thing on it.

:func:`geodesic` is the shortest free-space distance from every cell to a goal region (8-connected
grid, diagonal steps √2 cells; ``inf`` where unreachable), what ObjectNav's SPL and reward need.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.ndimage as ndi
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from .camera import Raster
from .house_layout import DEFAULT_SIZE, read_object_sizes
from .scene import Scene

__all__ = ["DEFAULT_SIZE", "DOOR_WIDTH", "ROBOT_RADIUS", "HouseRaster", "geodesic", "house_raster", "read_object_sizes"]

WALL_HEIGHT = 2.5
"""Wall height (m)."""
WALL_THICKNESS = 0.1
"""Wall thickness (m), centred on a room's outline."""
DOOR_WIDTH = 0.9
"""Door gap (m)."""
ROBOT_RADIUS = 0.18
"""The robot's radius for free space (m; Habitat's ObjectNav agent, which HSPNav's setup follows)."""
SUCCESS_DISTANCE = 1.0
"""HSPNav Sec. III-A: success is stopping within 1.0 m of the goal (the success region of :func:`geodesic`)."""
FLOOR, WALL = 0, 1


@dataclass
class HouseRaster:
    """A house on a grid; see the module docstring.

    Attributes:
        raster: Heights and label ids (what the camera renders).
        free: Cells the robot's centre may occupy.
        doors: Cells of door gaps.
        classes: Object classes of label ids 2, 3, ...
        unsized: Classes drawn with :data:`DEFAULT_SIZE`.
        boxes: Per object (x0, y0, x1, y1, height) in metres.
        void: Cells outside every room, wall and door (nothing there to see or complete).
    """

    raster: Raster
    free: NDArray[np.bool_]
    doors: NDArray[np.bool_]
    classes: list[str]
    unsized: list[str] = field(default_factory=list)
    boxes: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 5)))
    void: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), bool))

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """The (row, col) of a world point."""
        r = self.raster
        return int((y - r.origin[1]) // r.resolution), int((x - r.origin[0]) // r.resolution)


def house_raster(
    scene: Scene,
    resolution: float = 0.05,
    sizes: Mapping[str, tuple[float, float, float]] | None = None,
    classes: Sequence[str] | None = None,
    margin: float = 0.5,
) -> HouseRaster:
    """Draw ``scene`` (rooms, doors, objects) on a grid of ``resolution`` metres; see the module docstring."""
    sizes = read_object_sizes() if sizes is None else sizes
    boxes = np.array([room.box for room in scene.rooms], np.float64)
    lo, hi = boxes[:, :2].min(axis=0) - margin, boxes[:, 2:].max(axis=0) + margin
    shape = (math.ceil((hi[1] - lo[1]) / resolution), math.ceil((hi[0] - lo[0]) / resolution))
    height = np.zeros(shape, np.float32)
    label = np.zeros(shape, np.int16)
    inside = np.zeros(shape, bool)

    def span(a: float, b: float, origin: float, n: int) -> slice:
        return slice(max(0, math.floor((a - origin) / resolution)), min(n, math.ceil((b - origin) / resolution)))

    half = WALL_THICKNESS / 2
    for x0, y0, x1, y1 in boxes:
        inside[span(y0, y1, lo[1], shape[0]), span(x0, x1, lo[0], shape[1])] = True
    walls = np.zeros(shape, bool)
    for x0, y0, x1, y1 in boxes:
        for a, b, c, d in (
            (x0 - half, y0 - half, x1 + half, y0 + half),
            (x0 - half, y1 - half, x1 + half, y1 + half),
            (x0 - half, y0 - half, x0 + half, y1 + half),
            (x1 - half, y0 - half, x1 + half, y1 + half),
        ):
            walls[span(b, d, lo[1], shape[0]), span(a, c, lo[0], shape[1])] = True
    doors = np.zeros(shape, bool)
    w = DOOR_WIDTH / 2
    for x, y, _, _ in scene.doors:
        gap = (span(y - w, y + w, lo[1], shape[0]), span(x - half - resolution, x + half + resolution, lo[0], shape[1]))
        on_x = any(abs(x - b[0]) < 1e-6 or abs(x - b[2]) < 1e-6 for b in boxes)  # a wall at x = const
        if not on_x:
            gap = (
                span(y - half - resolution, y + half + resolution, lo[1], shape[0]),
                span(x - w, x + w, lo[0], shape[1]),
            )
        doors[gap] = True
    walls &= ~doors
    height[walls], label[walls] = WALL_HEIGHT, WALL
    void = ~inside & ~walls & ~doors
    names = list(classes) if classes is not None else sorted({o.name for o in scene.objects})
    index = {name: k for k, name in enumerate(names)}
    unsized: set[str] = set()
    drawn = []
    for obj in scene.objects:
        if obj.position is None or obj.name not in index:
            continue
        if obj.size is not None:  # the generator's box: centre and size
            bw, bd, h = obj.size
            bh = obj.position[2] + h / 2
        else:
            if obj.name not in sizes:
                unsized.add(obj.name)
            bw, bd, bh = sizes.get(obj.name, DEFAULT_SIZE)
        x, y = obj.position[0], obj.position[1]
        rows, cols = span(y - bd / 2, y + bd / 2, lo[1], shape[0]), span(x - bw / 2, x + bw / 2, lo[0], shape[1])
        region = height[rows, cols]
        taller = (region < bh) & ~walls[rows, cols]
        region[taller] = bh
        label[rows, cols][taller] = 2 + index[obj.name]
        drawn.append((x - bw / 2, y - bd / 2, x + bw / 2, y + bd / 2, bh))
    blocked = (height > 0) | void
    clearance = ndi.distance_transform_edt(~blocked) * resolution
    free = clearance > ROBOT_RADIUS
    raster = Raster(height, label, resolution, (float(lo[0]), float(lo[1])), floor_label=FLOOR)
    return HouseRaster(raster, free, doors, names, sorted(unsized), np.array(drawn).reshape(-1, 5), void)


def geodesic(
    free: NDArray[np.bool_],
    goal: NDArray[np.bool_],
    resolution: float = 0.05,
    within: float = SUCCESS_DISTANCE,
    walls: NDArray[np.bool_] | None = None,
) -> NDArray[np.float32]:
    """Shortest free-space distance (m) from each free cell to the goal region (8-connected; ``inf`` unreachable).

    The goal region is the free cells within ``within`` metres (straight line) of a ``goal`` cell (an
    object's footprint, which the robot cannot stand on) and on its side of any wall (``walls``: no cell of
    the region is reached through one): ObjectNav's success region.
    """
    n_rows, n_cols = free.shape
    near = ndi.distance_transform_edt(~goal) * resolution <= within
    if walls is not None:  # only what 8-connected steps around walls reach within the same distance
        steps = max(1, math.ceil(within / resolution))
        near &= ndi.binary_dilation(goal, structure=np.ones((3, 3), bool), iterations=steps, mask=~walls)
    goal = near & free
    passable = free
    ids = np.full(free.shape, -1, np.int64)
    ids[passable] = np.arange(int(passable.sum()))
    rows, cols, weights = [], [], []
    for dr, dc, cost in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2)), (1, -1, math.sqrt(2))):
        if dc >= 0:
            a, b = ids[: n_rows - dr, : n_cols - dc], ids[dr:, dc:]
        else:
            a, b = ids[: n_rows - dr, -dc:], ids[dr:, : n_cols + dc]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
        weights.append(np.full(int(ok.sum()), cost))
    r, c, wts = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    n = int(passable.sum())
    graph = sp.csr_matrix((wts, (r, c)), shape=(n, n))
    sources = ids[goal & passable]
    out = np.full(free.shape, np.inf, np.float32)
    if sources.size == 0:
        return out
    dist = dijkstra(graph, directed=False, indices=sources, min_only=True)
    out[passable] = (dist * resolution).astype(np.float32)
    return out
