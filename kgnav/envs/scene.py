"""A scene: a navigation graph with room labels, objects and what each viewpoint sees.

Real scans get their objects from REVERIE placements (:func:`scene_from_reverie`); procedural houses
(:mod:`kgnav.envs.house`) make everything themselves. A scene writes itself out in the Matterport3D
connectivity and REVERIE object formats, so that ``kgnav eval`` scores houses like real scans.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from kgnav.datasets.vln import ObjectIndex
from kgnav.graph import NavGraph

I64 = NDArray[np.int64]


@dataclass(frozen=True)
class SceneObject:
    """One object instance.

    Attributes:
        obj_id: Id, unique in its scene (text, as REVERIE's).
        name: Class label ("dining table").
        node: The viewpoint nearest to it (-1 when unknown).
        room: Room type it stands in, when known.
        colour: Its colour, when known.
        position: ``(x, y, z)`` in metres, when known.
        relations: ``(relation, other obj_id)`` pairs, e.g. ``("on", "12")``.
        size: ``(width along x, depth along y, height)`` in metres, when known (``position`` is the centre).
    """

    obj_id: str
    name: str
    node: int = -1
    room: str | None = None
    colour: str | None = None
    position: tuple[float, float, float] | None = None
    relations: tuple[tuple[str, str], ...] = ()
    size: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Room:
    """A room of a floor plan: a type and an axis-aligned rectangle ``(x0, y0, x1, y1)`` in metres."""

    kind: str
    box: tuple[float, float, float, float]


@dataclass
class Scene:
    """A navigation graph and what is in it.

    Attributes:
        scan: Scene id (the scan id of a real scan).
        graph: Navigation graph.
        objects: Object instances.
        visible: For each node, the indices into :attr:`objects` visible from it.
        node_rooms: Room type of each node, when known.
        rooms: Floor-plan rooms (procedural houses).
        doors: Door positions ``(x, y)`` with the two room indices they join.
        dropped: Objects the house generator drew but found no place for.
    """

    scan: str
    graph: NavGraph
    objects: tuple[SceneObject, ...] = ()
    visible: tuple[I64, ...] = ()
    node_rooms: tuple[str, ...] | None = None
    rooms: tuple[Room, ...] = ()
    doors: tuple[tuple[float, float, int, int], ...] = field(default=())
    dropped: int = 0

    def __post_init__(self) -> None:
        if not self.visible:
            self.visible = tuple(np.zeros(0, dtype=np.int64) for _ in range(self.graph.num_nodes))

    @cached_property
    def object_index(self) -> dict[str, int]:
        """obj_id -> index into :attr:`objects`."""
        return {o.obj_id: k for k, o in enumerate(self.objects)}

    @cached_property
    def seen_from(self) -> tuple[I64, ...]:
        """For each object, the nodes it is visible from."""
        out: list[list[int]] = [[] for _ in self.objects]
        for node, objs in enumerate(self.visible):
            for k in objs.tolist():
                out[k].append(node)
        return tuple(np.array(v, dtype=np.int64) for v in out)

    def viewpoints_seeing(self, obj_id: str) -> list[str]:
        """Viewpoint ids from which object ``obj_id`` is visible."""
        ids = self.graph.ids
        return [ids[i] for i in self.seen_from[self.object_index[obj_id]].tolist()]

    def to_connectivity(self) -> list[dict[str, object]]:
        """The scene as Matterport3D connectivity records (``<scan>_connectivity.json``)."""
        g = self.graph
        adjacency = g.adjacency.toarray() > 0
        records = []
        for i, vp in enumerate(g.ids):
            x, y, z = (float(c) for c in g.pos[i])
            row = adjacency[i].tolist()
            records.append(
                {
                    "image_id": vp,
                    "pose": [1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1],
                    "included": True,
                    "unobstructed": row,
                    "visible": row,
                    "height": z,
                }
            )
        return records

    def objects_by_viewpoint(self) -> dict[str, list[list[object]]]:
        """The scene's placements in the REVERIE objects-by-viewpoint form: ``vp -> [[obj_id, name, 1]]``."""
        out: dict[str, list[list[object]]] = {}
        for node, objs in enumerate(self.visible):
            if objs.size:
                out[self.graph.ids[node]] = [[self.objects[k].obj_id, self.objects[k].name, 1] for k in objs.tolist()]
        return out


def _label(name: str) -> str:
    return name.replace("#", " ").replace("_", " ").strip()


def scene_from_reverie(graph: NavGraph, objects: ObjectIndex | None, scan: str | None = None) -> Scene:
    """A real scan's scene: its graph and the REVERIE objects each viewpoint sees.

    Object names lose REVERIE's ``#`` separators ("kitchen#counter" -> "kitchen counter"); an object's
    ``node`` is the viewpoint that sees it in the most views.
    """
    scan = scan or graph.name
    table: Mapping[str, Sequence[tuple[str, str, int]]] = objects.by_viewpoint.get(scan, {}) if objects else {}
    index: dict[str, int] = {}
    names: list[str] = []
    best: list[tuple[int, int]] = []
    visible: list[list[int]] = [[] for _ in range(graph.num_nodes)]
    for vp, rows in table.items():
        node = graph.index_of.get(vp)
        if node is None:
            continue
        for obj_id, name, views in rows:
            k = index.setdefault(obj_id, len(names))
            if k == len(names):
                names.append(_label(name))
                best.append((-1, -1))
            if views > best[k][0]:
                best[k] = (views, node)
            visible[node].append(k)
    objs = tuple(SceneObject(obj_id, names[k], node=best[k][1]) for obj_id, k in index.items())
    return Scene(scan, graph, objs, tuple(np.array(v, dtype=np.int64) for v in visible))
