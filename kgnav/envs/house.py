"""Procedural houses drawn from household knowledge: the scenes that need no data.

A seeded generator (:class:`HouseGenerator`) lays a floor plan out by binary space partition, gives the
rooms types drawn from the knowledge priors (how much a room type holds, ``AtLocation`` mass) so that
adjacent rooms agree with the room-to-room prior (``ConnectedTo`` facts), joins rooms by doors along a
spanning tree of that prior (plus extra doors), puts viewpoints on a 1.5-2.5 m lattice inside each room
and one in each doorway, and draws objects (with colours and on/near relations) by P(object | room), which
:func:`~kgnav.envs.house_layout.layout_room` stands in the room with their sizes, realising the relations.
The same seed always gives the same house.

Examples:
    >>> gen = HouseGenerator()
    >>> house = gen.generate(seed=3)
    >>> again = gen.generate(seed=3)
    >>> house.objects == again.objects, house.graph.num_nodes > 20, len(house.graph.components()) == 1
    (True, True, True)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError
from kgnav.graph import NavGraph
from kgnav.knowledge import KnowledgeGraph, default_knowledge
from kgnav.knowledge.placement import Placement
from kgnav.knowledge.priors import object_room_prior

from .house_layout import DEFAULT_SIZE, layout_room, read_object_sizes
from .scene import Room, Scene, SceneObject

F = NDArray[np.float64]
SPATIAL_RELATIONS = ("on", "in", "near", "next to", "under", "above")
ROOM_ADJACENCY = "ConnectedTo"
REPEATABLE = frozenset({"bedroom", "bathroom"})
SMALL_ROOMS = frozenset({"closet", "pantry", "bathroom", "laundry room", "utility room", "wine cellar", "spa"})
CAMERA_HEIGHT = 1.5
"""Viewpoint height above the floor (m), about a Matterport3D camera's."""


@dataclass(frozen=True)
class HouseConfig:
    """How houses are drawn.

    Defaults make their graphs look like the 90 Matterport3D scans (nodes per scene, degree, edge
    lengths; ``benchmarks/bench_envs.py`` prints the comparison).

    Attributes:
        rooms: Range of the number of rooms (inclusive).
        room_area: Range of the mean room area (m²) that sizes the footprint.
        spacing: Range of the viewpoint lattice spacing (m); issue-level spec 1.5-2.5 m.
        jitter: Uniform position noise of lattice viewpoints (m).
        diagonal_rate: Probability that a lattice diagonal is an edge.
        extra_door_rate: Probability of a door between adjacent rooms beyond the spanning tree, scaled
            by the room-to-room prior.
        objects_per_room: Range of object instances per room (inclusive).
        visibility: Radius (m) within which an object is visible from a viewpoint of its room.
        required: Room types every house has.
    """

    rooms: tuple[int, int] = (7, 13)
    room_area: tuple[float, float] = (26.0, 52.0)
    spacing: tuple[float, float] = (1.5, 2.5)
    jitter: float = 0.2
    diagonal_rate: float = 0.6
    extra_door_rate: float = 0.5
    objects_per_room: tuple[int, int] = (4, 9)
    visibility: float = 5.0
    required: tuple[str, ...] = ("hallway", "living room", "kitchen", "bedroom", "bathroom")

    def __post_init__(self) -> None:
        for name in ("rooms", "room_area", "spacing", "objects_per_room"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(name, (lo, hi), fix="give a range (low, high) with 0 < low <= high")
        if self.rooms[0] < len(self.required):
            raise ConfigError("rooms", self.rooms, fix=f"at least {len(self.required)} rooms hold the required ones")


class HousePriors:
    """The numbers a house is drawn from, read once from a knowledge graph.

    Args:
        kg: Knowledge graph (the shipped default when omitted).
        objects: Object vocabulary to place (every object the graph locates by default).
        rooms: Room types (the graph's ``IsA room`` entities by default).
        placement: Room weights found for a vocabulary beyond ``kg``
            (:func:`kgnav.knowledge.placement.place_labels`); its labels and weights replace ``objects``.
        sizes: ``class → (width, depth, height)`` (the shipped ``knowledge/object_sizes.csv`` by default); a
            class without one gets :data:`~kgnav.envs.house_layout.DEFAULT_SIZE` and is listed in ``unsized``.
    """

    def __init__(
        self,
        kg: KnowledgeGraph | None = None,
        objects: Sequence[str] | None = None,
        rooms: Sequence[str] | None = None,
        placement: Placement | None = None,
        sizes: Mapping[str, tuple[float, float, float]] | None = None,
    ) -> None:
        kg = kg if kg is not None else default_knowledge()
        if placement is not None:
            self.objects, self.rooms = list(placement.labels), list(placement.rooms)
            self.counts: F = placement.counts
        else:
            prior = object_room_prior(kg, rooms=rooms, objects=objects, alpha=0.0)
            keep = prior.counts.sum(axis=1) > 0
            self.objects = [o for o, k in zip(prior.objects, keep, strict=True) if k]
            self.rooms = prior.rooms
            self.counts = prior.counts[keep]  # (O, R)
        mass = self.counts.sum(axis=0)
        self.room_weight: F = mass / mass.sum()
        self.adjacency: F = room_adjacency(kg, self.rooms)
        self.colours = {o: _tails(kg, o, "HasColor") for o in self.objects}
        self.relations = {o: [(r, t) for r in SPATIAL_RELATIONS for t, _ in _tails(kg, o, r)] for o in self.objects}
        table = read_object_sizes() if sizes is None else sizes
        self.sizes = {o: table.get(o, DEFAULT_SIZE) for o in self.objects}
        self.unsized = sorted(o for o in self.objects if o not in table)


def _tails(kg: KnowledgeGraph, term: str, relation: str) -> list[tuple[str, float]]:
    if relation not in kg.relation_index or kg.aliases.canonical(term) not in kg.entity_index:
        return []
    return [(f.tail, f.weight) for f in kg.facts(term, relation)]


def room_adjacency(kg: KnowledgeGraph, rooms: Sequence[str]) -> F:
    """Symmetric room-to-room weights from ``ConnectedTo`` facts, plus 0.1 everywhere (any two rooms may adjoin)."""
    index = {r: i for i, r in enumerate(rooms)}
    a = np.full((len(rooms), len(rooms)), 0.1)
    for room in rooms:
        for tail, w in _tails(kg, room, ROOM_ADJACENCY):
            if tail in index:
                a[index[room], index[tail]] = a[index[tail], index[room]] = max(a[index[room], index[tail]], w)
    return a


class HouseGenerator:
    """Draws houses; see the module docstring.

    Args:
        priors: Where room types, objects, colours and relations come from.
        config: Sizes and rates.
    """

    def __init__(self, priors: HousePriors | None = None, config: HouseConfig | None = None) -> None:
        self.priors = priors if priors is not None else HousePriors()
        self.config = config or HouseConfig()

    def generate(self, seed: int, scan: str | None = None) -> Scene:
        """The house of ``seed`` (deterministic)."""
        rng = np.random.default_rng([seed, 0x4B474E])
        boxes = _floor_plan(rng, self.config)
        walls = _shared_walls(boxes)
        kinds = self._room_types(rng, boxes, walls)
        doors = self._doors(rng, kinds, walls)
        ids, pos, room_of, edges, door_nodes = _viewpoints(rng, self.config, boxes, doors)
        node_rooms = tuple(kinds[r] for r in room_of)
        graph = NavGraph.from_edges(
            ids,
            pos,
            np.array(edges, dtype=np.int64).reshape(-1, 2),
            attrs={"room": np.array(node_rooms), "door": door_nodes},
            name=scan or f"house{seed}",
        )
        objects, visible, dropped = self._objects(rng, boxes, kinds, pos, room_of, door_nodes, doors)
        rooms = tuple(Room(k, b) for k, b in zip(kinds, boxes, strict=True))
        door_list = tuple((x, y, a, b) for (a, b), (x, y) in doors.items())
        return Scene(graph.name, graph, objects, visible, node_rooms, rooms, door_list, dropped)

    def _room_types(
        self, rng: np.random.Generator, boxes: list[Box], walls: Mapping[tuple[int, int], Wall]
    ) -> list[str]:
        p = self.priors
        index = {r: i for i, r in enumerate(p.rooms)}
        degree = np.zeros(len(boxes))
        for a, b in walls:
            degree[a] += 1
            degree[b] += 1
        order = _bfs_order(int(np.argmax(degree)), walls, len(boxes))
        required = [r for r in self.config.required if r in index]
        kinds: list[str | None] = [None] * len(boxes)
        for k, box in enumerate(order):
            if k == 0 and "hallway" in required:
                kinds[box] = "hallway"
                required.remove("hallway")
                continue
            weight = p.room_weight.copy()
            for other in _neighbours(box, walls):
                if kinds[other] is not None:
                    weight *= p.adjacency[index[kinds[other]]]  # type: ignore[index]
            area = (boxes[box][2] - boxes[box][0]) * (boxes[box][3] - boxes[box][1])
            weight *= np.array([0.2 if (r in SMALL_ROOMS) == (area > 20) else 1.0 for r in p.rooms])
            weight *= np.array([0.15 ** kinds.count(r) if r not in REPEATABLE else 1.0 for r in p.rooms])
            left = len(boxes) - k
            if required and left <= len(required) + 2:  # keep room for the required types
                weight = np.array([w if r in required else 0.0 for r, w in zip(p.rooms, weight, strict=True)])
            choice = p.rooms[int(rng.choice(len(p.rooms), p=weight / weight.sum()))]
            kinds[box] = choice
            if choice in required:
                required.remove(choice)
        return [k or "room" for k in kinds]

    def _doors(self, rng: np.random.Generator, kinds: list[str], walls: Mapping[tuple[int, int], Wall]) -> Doors:
        p = self.priors
        index = {r: i for i, r in enumerate(p.rooms)}
        score = {e: p.adjacency[index[kinds[e[0]]], index[kinds[e[1]]]] for e in walls}
        parent = list(range(len(kinds)))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        chosen: list[tuple[int, int]] = []
        for e in sorted(walls, key=lambda e: -(score[e] + rng.random())):
            ra, rb = find(e[0]), find(e[1])
            if ra != rb:
                parent[ra] = rb
                chosen.append(e)
            elif rng.random() < self.config.extra_door_rate * score[e] / 3.0:
                chosen.append(e)
        doors: Doors = {}
        for a, b in sorted(chosen):
            axis, at, lo, hi = walls[(a, b)]
            t = float(rng.uniform(lo + 0.6, hi - 0.6))
            doors[(a, b)] = (at, t) if axis == 0 else (t, at)
        return doors

    def _objects(
        self,
        rng: np.random.Generator,
        boxes: list[Box],
        kinds: list[str],
        pos: F,
        room_of: NDArray[np.int64],
        door_nodes: NDArray[np.bool_],
        doors: Doors,
    ) -> tuple[tuple[SceneObject, ...], tuple[NDArray[np.int64], ...], int]:
        p, cfg = self.priors, self.config
        index = {r: i for i, r in enumerate(p.rooms)}
        drawn: list[tuple[int, list[str], F, list[str | None]]] = []
        for r, (kind, box) in enumerate(zip(kinds, boxes, strict=True)):
            weights = p.counts[:, index[kind]] if kind in index else np.zeros(len(p.objects))
            if weights.sum() == 0:
                continue
            lo, hi = cfg.objects_per_room
            k = min(int(rng.integers(lo, hi + 1)), int((weights > 0).sum()))
            names = [p.objects[i] for i in rng.choice(len(p.objects), size=k, replace=False, p=weights / weights.sum())]
            anchors, colours = np.zeros((k, 2)), []
            for j, name in enumerate(names):
                anchors[j] = rng.uniform(box[0] + 0.3, box[2] - 0.3), rng.uniform(box[1] + 0.3, box[3] - 0.3)
                options = p.colours.get(name, [])
                colours.append(
                    options[int(rng.choice(len(options), p=_norm([w for _, w in options])))][0] if options else None
                )
            drawn.append((r, names, anchors, colours))
        door_rooms: dict[int, set[int]] = {i: set() for i in np.flatnonzero(door_nodes).tolist()}
        for (a, b), _ in doors.items():
            for i in door_rooms:
                if room_of[i] in (a, b):
                    door_rooms[i].update((a, b))
        objects: list[SceneObject] = []
        seen: list[list[int]] = [[] for _ in range(len(pos))]
        dropped = 0
        for r, names, anchors, colours in drawn:
            box, kind = boxes[r], kinds[r]
            related = _relate(names, p.relations)
            room_doors = np.array([xy for (a, b), xy in doors.items() if r in (a, b)], np.float64).reshape(-1, 2)
            sizes = [p.sizes[name] for name in names]
            boxes_ = layout_room(rng, box, sizes, related, anchors, room_doors)
            mine = np.flatnonzero((room_of == r) & ~door_nodes)
            viewers = np.array(sorted(set(mine.tolist()) | {i for i, rs in door_rooms.items() if r in rs}))
            ids: dict[int, str] = {}
            for j, placed in enumerate(boxes_):
                if placed is not None:
                    ids[j] = str(len(objects) + len(ids))
            dropped += len(names) - len(ids)
            for j, placed in enumerate(boxes_):
                if placed is None:
                    continue
                xy = np.array([placed.x, placed.y])
                near = mine[int(np.argmin(np.linalg.norm(pos[mine, :2] - xy, axis=1)))]
                rel = tuple((name, ids[t]) for name, t in related[j] if t in ids)
                centre, size = (placed.x, placed.y, placed.z), (placed.w, placed.d, placed.h)
                objects.append(SceneObject(ids[j], names[j], int(near), kind, colours[j], centre, rel, size))
                close = viewers[np.linalg.norm(pos[viewers, :2] - xy, axis=1) <= cfg.visibility]
                for v in {int(near), *close.tolist()}:
                    seen[v].append(len(objects) - 1)
        return tuple(objects), tuple(np.array(sorted(v), dtype=np.int64) for v in seen), dropped


Box = tuple[float, float, float, float]
Wall = tuple[int, float, float, float]  # axis (0: wall at x = at, 1: at y = at), at, low, high
Doors = dict[tuple[int, int], tuple[float, float]]


def _norm(w: Sequence[float]) -> F:
    a = np.asarray(w, dtype=np.float64)
    out: F = a / a.sum()
    return out


def _relate(names: Sequence[str], relations: Mapping[str, list[tuple[str, str]]]) -> list[list[tuple[str, int]]]:
    """The knowledge graph's spatial relations between one room's objects: per object ``(relation, other index)``."""
    first: dict[str, int] = {}
    for k, name in enumerate(names):
        first.setdefault(name, k)
    return [
        [(r, first[t]) for r, t in relations.get(name, []) if t in first and first[t] != k]
        for k, name in enumerate(names)
    ]


def _floor_plan(rng: np.random.Generator, cfg: HouseConfig) -> list[Box]:
    """Binary space partition of a rectangular footprint into ``n`` rooms (largest split first)."""
    n = int(rng.integers(cfg.rooms[0], cfg.rooms[1] + 1))
    area = n * rng.uniform(*cfg.room_area)
    aspect = rng.uniform(1.0, 1.6)
    w = round(float(np.sqrt(area * aspect)), 1)
    h = round(area / w, 1)
    boxes: list[Box] = [(0.0, 0.0, w, h)]
    while len(boxes) < n:
        k = max(range(len(boxes)), key=lambda i: (boxes[i][2] - boxes[i][0]) * (boxes[i][3] - boxes[i][1]))
        x0, y0, x1, y1 = boxes.pop(k)
        t = rng.uniform(0.35, 0.65)
        if x1 - x0 >= y1 - y0:
            cut = round(x0 + t * (x1 - x0), 1)
            boxes += [(x0, y0, cut, y1), (cut, y0, x1, y1)]
        else:
            cut = round(y0 + t * (y1 - y0), 1)
            boxes += [(x0, y0, x1, cut), (x0, cut, x1, y1)]
    return boxes


def _shared_walls(boxes: list[Box], min_length: float = 1.4) -> dict[tuple[int, int], Wall]:
    walls: dict[tuple[int, int], Wall] = {}
    for a, (ax0, ay0, ax1, ay1) in enumerate(boxes):
        for b in range(a + 1, len(boxes)):
            bx0, by0, bx1, by1 = boxes[b]
            for axis, touch, lo, hi in (
                (
                    0,
                    ax1 if _near(ax1, bx0) else ax0 if _near(ax0, bx1) else None,
                    max(ay0, by0),
                    min(ay1, by1),
                ),
                (
                    1,
                    ay1 if _near(ay1, by0) else ay0 if _near(ay0, by1) else None,
                    max(ax0, bx0),
                    min(ax1, bx1),
                ),
            ):
                if touch is not None and hi - lo >= min_length:
                    walls[(a, b)] = (axis, float(touch), float(lo), float(hi))
    return walls


def _near(a: float, b: float) -> bool:
    return abs(a - b) < 1e-6


def _neighbours(box: int, walls: Mapping[tuple[int, int], Wall]) -> list[int]:
    return [b if a == box else a for a, b in walls if box in (a, b)]


def _bfs_order(start: int, walls: Mapping[tuple[int, int], Wall], n: int) -> list[int]:
    order, seen = [start], {start}
    for box in order:
        for other in sorted(_neighbours(box, walls)):
            if other not in seen:
                seen.add(other)
                order.append(other)
    return order + [b for b in range(n) if b not in seen]


def _viewpoints(
    rng: np.random.Generator, cfg: HouseConfig, boxes: list[Box], doors: Doors
) -> tuple[list[str], F, NDArray[np.int64], list[tuple[int, int]], NDArray[np.bool_]]:
    """Lattice viewpoints per room, one per doorway, and their edges."""
    spacing = rng.uniform(*cfg.spacing)
    pos: list[tuple[float, float]] = []
    room_of: list[int] = []
    edges: list[tuple[int, int]] = []
    members: list[NDArray[np.int64]] = []
    for r, (x0, y0, x1, y1) in enumerate(boxes):
        nx, ny = max(1, round((x1 - x0) / spacing)), max(1, round((y1 - y0) / spacing))
        grid = np.arange(len(pos), len(pos) + nx * ny).reshape(nx, ny)
        for i in range(nx):
            for j in range(ny):
                jx, jy = rng.uniform(-cfg.jitter, cfg.jitter, 2)
                pos.append((x0 + (i + 0.5) * (x1 - x0) / nx + jx, y0 + (j + 0.5) * (y1 - y0) / ny + jy))
                room_of.append(r)
        edges += [(int(a), int(b)) for a, b in zip(grid[:-1].ravel(), grid[1:].ravel(), strict=True)]
        edges += [(int(a), int(b)) for a, b in zip(grid[:, :-1].ravel(), grid[:, 1:].ravel(), strict=True)]
        for a, b in (
            *zip(grid[:-1, :-1].ravel(), grid[1:, 1:].ravel(), strict=True),
            *zip(grid[1:, :-1].ravel(), grid[:-1, 1:].ravel(), strict=True),
        ):
            if rng.random() < cfg.diagonal_rate:
                edges.append((int(a), int(b)))
        members.append(grid.ravel())
    xy = np.array(pos)
    door_flags = [False] * len(pos)
    for (ra, rb), (dx, dy) in doors.items():
        d = len(pos)
        pos.append((dx, dy))
        room_of.append(ra)
        door_flags.append(True)
        for room in (ra, rb):
            near = members[room][np.argsort(np.linalg.norm(xy[members[room]] - (dx, dy), axis=1))]
            edges += [(d, int(v)) for v in near[: 1 + int(rng.random() < 0.5)]]
    xyz = np.column_stack([np.array(pos), np.full(len(pos), CAMERA_HEIGHT)])
    ids = [f"vp{k:03d}" for k in range(len(pos))]
    return ids, xyz, np.array(room_of, dtype=np.int64), edges, np.array(door_flags)


__all__ = ["HouseConfig", "HouseGenerator", "HousePriors", "room_adjacency"]
