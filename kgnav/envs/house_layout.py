"""Where a room's objects stand: sized boxes that meet neither walls, doorways nor each other.

The house generator draws a room's object classes and the knowledge's spatial relations between them;
:func:`layout_room` then gives each object a footprint of its class's size (``knowledge/object_sizes.csv``,
turned by 0° or 90°) and a height:

- an object that is ``on`` / ``in`` another one it fits on stands on it (``on``: on its top; ``in``: inside
  it when lower than it) — the only overlap allowed;
- an object ``near`` / ``next to`` / ``under`` / ``above`` another one stands beside it, its footprint
  0.05-0.30 m from the other's (``under`` / ``above`` are realised as beside: a 2.5-D house has no room
  beneath furniture);
- any other object (and one whose relation cannot be met) stands anywhere free on the floor, first tried
  at the generator's drawn point.

Floor footprints keep :data:`WALL_CLEARANCE` from the room's outline, :data:`DOOR_CLEARANCE` from every
door of the room (a 0.9 m door plus a 0.18 m robot) and :data:`GAP` from each other; the floor objects
of a room cover at most :data:`MAX_COVER` of its area. An object that finds no place in
:data:`TRIES` draws is left out (the scene counts them).

Relations are met in a dependency order (a support before what stands on it); of an object's several
relations the first ``on`` / ``in`` one that fits is its anchor, else its first beside-relation.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import DataFormatError, DataNotFound
from kgnav.paths import knowledge_root

from .scene import Scene

__all__ = [
    "DEFAULT_SIZE",
    "DOOR_CLEARANCE",
    "GAP",
    "MAX_COVER",
    "Placed",
    "layout_room",
    "read_object_sizes",
    "relation_distances",
]

SUPPORT = frozenset({"on", "in"})
BESIDE = frozenset({"near", "next to", "under", "above"})
WALL_CLEARANCE = 0.06
"""Distance (m) from a floor footprint to the room's outline (the wall's half thickness and 1 cm)."""
DOOR_CLEARANCE = 0.65
"""Distance (m) from a floor footprint to a door's centre: half the 0.9 m door and the 0.18 m robot radius."""
GAP = 0.02
"""Least distance (m) between two floor footprints."""
BESIDE_GAP = (0.05, 0.30)
"""Range of the footprint gap (m) of an object standing beside the one it relates to."""
MAX_COVER = 0.35
"""Largest fraction of a room's floor its floor objects cover."""
TRIES = 40
"""Draws per object before it is left out."""
DEFAULT_SIZE = (0.4, 0.4, 0.5)
"""Width, depth, height (m) of an object whose class has no size."""


@lru_cache(maxsize=4)
def read_object_sizes(path: str | None = None) -> dict[str, tuple[float, float, float]]:
    """``class → (width, depth, height)`` from ``object_sizes.csv`` (the shipped one by default).

    Raises:
        DataNotFound: No such file.
        DataFormatError: A row without three positive sizes (naming file and line).
    """
    file = Path(path) if path else knowledge_root() / "object_sizes.csv"
    if not file.is_file():
        raise DataNotFound(file, what="object size table", fix="reinstall kgnav or point at object_sizes.csv")
    out: dict[str, tuple[float, float, float]] = {}
    with file.open(encoding="utf-8", newline="") as fh:
        for number, row in enumerate(csv.DictReader(fh), 2):
            try:
                size = (float(row["width"]), float(row["depth"]), float(row["height"]))
            except (KeyError, TypeError, ValueError):
                raise DataFormatError(
                    f"row {row}", source=str(file), line=number, fix="columns class,width,depth,height in metres"
                ) from None
            if min(size) <= 0 or not all(math.isfinite(v) for v in size):
                raise DataFormatError(
                    f"size {size} of {row['class']!r}", source=str(file), line=number, fix="positive sizes in metres"
                )
            out[row["class"].strip()] = size
    return out


@dataclass(frozen=True)
class Placed:
    """One object's box: centre ``(x, y, z)``, footprint ``(w, d)`` along x / y, height ``h``, its support."""

    x: float
    y: float
    z: float
    w: float
    d: float
    h: float
    support: int = -1

    @property
    def box(self) -> tuple[float, float, float, float]:
        """The footprint ``(x0, y0, x1, y1)``."""
        return (self.x - self.w / 2, self.y - self.d / 2, self.x + self.w / 2, self.y + self.d / 2)

    @property
    def top(self) -> float:
        """Height of the top face (m)."""
        return self.z + self.h / 2


def _gap(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Footprint distance between box ``a`` (4,) and boxes ``b`` (n, 4): 0 when they overlap."""
    dx = np.maximum(0.0, np.maximum(b[:, 0] - a[2], a[0] - b[:, 2]))
    dy = np.maximum(0.0, np.maximum(b[:, 1] - a[3], a[1] - b[:, 3]))
    out: NDArray[np.float64] = np.hypot(dx, dy)
    return out


def _overlap(a: NDArray[np.float64], b: NDArray[np.float64], gap: float) -> bool:
    """Whether box ``a`` comes within ``gap`` of any of boxes ``b``."""
    if not len(b):
        return False
    return bool(
        np.any((a[0] < b[:, 2] + gap) & (b[:, 0] < a[2] + gap) & (a[1] < b[:, 3] + gap) & (b[:, 1] < a[3] + gap))
    )


def layout_room(
    rng: np.random.Generator,
    box: tuple[float, float, float, float],
    sizes: Sequence[tuple[float, float, float]],
    relations: Sequence[Sequence[tuple[str, int]]],
    anchors: NDArray[np.float64],
    doors: NDArray[np.float64],
) -> list[Placed | None]:
    """Boxes for one room's objects (``None``: left out); see the module docstring.

    Args:
        rng: Source of the draws.
        box: The room ``(x0, y0, x1, y1)``.
        sizes: Per object ``(width, depth, height)``.
        relations: Per object ``(relation, index of the other object)``.
        anchors: ``(n, 2)`` first points to try for a floor object.
        doors: ``(m, 2)`` door centres on this room's outline.
    """
    n = len(sizes)
    x0, y0, x1, y1 = box
    cover_left = MAX_COVER * (x1 - x0) * (y1 - y0)
    placed: list[Placed | None] = [None] * n
    floor = np.zeros((0, 4))
    on_support: dict[int, list[int]] = {}

    def fits(inner: tuple[float, float], outer: Placed) -> tuple[float, float] | None:
        for w, d in ((inner[0], inner[1]), (inner[1], inner[0])):
            if w <= outer.w and d <= outer.d:
                return w, d
        return None

    anchor: list[tuple[str, int] | None] = []
    for i in range(n):
        rel = [(r, j) for r, j in relations[i] if j != i]
        pick = next((rj for rj in rel if rj[0] in SUPPORT), None) or next((rj for rj in rel if rj[0] in BESIDE), None)
        anchor.append(pick)

    def free_ok(b: NDArray[np.float64], w: float, d: float) -> bool:
        if b[0] < x0 + WALL_CLEARANCE or b[1] < y0 + WALL_CLEARANCE:
            return False
        if b[2] > x1 - WALL_CLEARANCE or b[3] > y1 - WALL_CLEARANCE:
            return False
        if len(doors) and np.any(_gap(b, np.column_stack([doors, doors])) < DOOR_CLEARANCE):
            return False
        return not _overlap(b, floor, GAP) and w * d <= cover_left

    def on_floor(i: int, w: float, d: float, h: float, x: float, y: float) -> Placed | None:
        b = np.array([x - w / 2, y - d / 2, x + w / 2, y + d / 2])
        return Placed(x, y, h / 2, w, d, h) if free_ok(b, w, d) else None

    def place_free(i: int) -> Placed | None:
        w0, d0, h = sizes[i]
        for t in range(TRIES):
            w, d = (w0, d0) if rng.random() < 0.5 else (d0, w0)
            if t == 0:
                x, y = float(anchors[i, 0]), float(anchors[i, 1])
            else:
                lo_x, hi_x = x0 + WALL_CLEARANCE + w / 2, x1 - WALL_CLEARANCE - w / 2
                lo_y, hi_y = y0 + WALL_CLEARANCE + d / 2, y1 - WALL_CLEARANCE - d / 2
                if lo_x > hi_x or lo_y > hi_y:
                    continue
                x, y = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y))
            if (p := on_floor(i, w, d, h, x, y)) is not None:
                return p
        return None

    def place_beside(i: int, other: Placed) -> Placed | None:
        w0, d0, h = sizes[i]
        for _ in range(TRIES // 2):
            w, d = (w0, d0) if rng.random() < 0.5 else (d0, w0)
            g = float(rng.uniform(*BESIDE_GAP))
            side = int(rng.integers(4))
            if side < 2:  # left / right of the other's footprint
                x = other.x + (1 if side else -1) * (other.w / 2 + g + w / 2)
                y = float(other.y + rng.uniform(-(other.d + d) / 2 + 0.1, (other.d + d) / 2 - 0.1))
            else:
                y = other.y + (1 if side == 3 else -1) * (other.d / 2 + g + d / 2)
                x = float(other.x + rng.uniform(-(other.w + w) / 2 + 0.1, (other.w + w) / 2 - 0.1))
            if (p := on_floor(i, w, d, h, x, y)) is not None:
                return p
        return None

    def place_on(i: int, rel: str, j: int, other: Placed) -> Placed | None:
        wd = fits((sizes[i][0], sizes[i][1]), other)
        if wd is None:
            return None
        w, d = wd
        h = sizes[i][2]
        mine = [placed[k] for k in on_support.get(j, [])]
        boxes = np.array([p.box for p in mine if p is not None]).reshape(-1, 4)
        for _ in range(TRIES // 2):
            x = float(rng.uniform(other.x - (other.w - w) / 2, other.x + (other.w - w) / 2))
            y = float(rng.uniform(other.y - (other.d - d) / 2, other.y + (other.d - d) / 2))
            b = np.array([x - w / 2, y - d / 2, x + w / 2, y + d / 2])
            if _overlap(b, boxes, 0.0):
                continue
            inside = rel == "in" and h < other.h - 0.04
            z = other.z - other.h / 2 + 0.02 + h / 2 if inside else other.top + h / 2
            return Placed(x, y, z, w, d, h, support=j)
        return None

    todo = list(range(n))
    while todo:
        progress = False
        for i in list(todo):
            a = anchor[i]
            if a is not None and a[1] in todo and a[1] != i:
                continue
            todo.remove(i)
            progress = True
            p: Placed | None = None
            if a is not None and placed[a[1]] is not None:
                other = placed[a[1]]
                assert other is not None
                if a[0] in SUPPORT:
                    p = place_on(i, a[0], a[1], other)
                else:  # beside something standing on a support: beside the support
                    base = placed[other.support] if other.support >= 0 else other
                    p = place_beside(i, base) if base is not None else None
            if p is None:
                p = place_free(i)
            if p is not None:
                placed[i] = p
                if p.support >= 0:
                    on_support.setdefault(p.support, []).append(i)
                else:
                    floor = np.vstack([floor, np.array(p.box)])
                    cover_left -= p.w * p.d
        if not progress:  # a cycle of anchors: free the first one
            anchor[todo[0]] = None
    return placed


def relation_distances(scene: Scene) -> tuple[list[str], NDArray[np.float64]]:
    """A house's recorded spatial relations and, per relation, (footprint gap, centre distance) in metres.

    Objects without a size or position (a scene from elsewhere) give ``inf``.
    """
    boxes = {o.obj_id: Placed(*o.position, *o.size) for o in scene.objects if o.position and o.size}
    relations = [(r, o.obj_id, t) for o in scene.objects for r, t in o.relations]
    out = np.full((len(relations), 2), np.inf)
    for k, (_, a, b) in enumerate(relations):
        pa, pb = boxes.get(a), boxes.get(b)
        if pa is None or pb is None:
            continue
        out[k, 0] = float(_gap(np.array(pa.box), np.array([pb.box]))[0])
        out[k, 1] = float(np.hypot(pa.x - pb.x, pa.y - pb.y))
    return [r for r, _, _ in relations], out
