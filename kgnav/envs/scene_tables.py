"""Per-scene tables of the graph navigation environment: padded neighbour rows, directions, label slots.

Built once per scene, vectorised over the CSR edges, and read-only: every episode on the scene (and
every lock-step copy of an environment) shares them. The geometry seen on arriving along each edge is
precomputed, with the same float32 operations as the direct computation (:func:`_relative`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .scene import Scene

I64 = NDArray[np.int64]

__all__ = ["SceneTables", "build_tables", "label_slots"]


@dataclass
class SceneTables:
    """Per-scene arrays built once: padded neighbour tables, directions, labels, object slots."""

    neighbours: I64  # (N, D) node ids, -1 pad
    neighbours_pad: I64  # (N, D) node ids, N pad (indexes an all -1 row)
    neighbour_pos: NDArray[np.float32]  # (N, D, 3) neighbour positions, 0 pad
    direction: NDArray[np.float32]  # (N, D, 3) absolute heading, elevation, distance
    labels: I64  # (N + 1, L) label ids, -1 pad; last row all -1
    slots: I64  # (N, L) object index per label slot, -1 pad
    adjacency: list[list[tuple[int, float]]]
    nbr_lists: list[list[int]]
    nbr_sets: list[frozenset[int]]
    degree: list[int]
    pos: NDArray[np.float32]
    rooms: I64  # (N + 1,) room id per node, -1 unknown; last entry -1
    label_dist: NDArray[np.float32]  # (N + 1, L) metres to each slot's object, -1 unknown or pad
    named: NDArray[np.int8]  # (N + 1, L) 1 where a label slot shows an object (no noise)
    hop_edge: list[dict[int, int]]  # hop_edge[u][v]: index of the edge u -> v (CSR order)
    edge_heading: list[float]  # heading on arriving along each edge (as _heading computes it)
    edge_length: list[float]  # metres
    edge_view: list[tuple[NDArray[np.float32], NDArray[np.float32]]]  # geometry and wrapped heading on arrival
    static: list[tuple[NDArray[Any], ...] | None]  # per node: views of the rows observed there (built lazily)


def _readonly(*arrays: NDArray[Any]) -> tuple[NDArray[Any], ...]:
    """The arrays, made read-only: tables every episode shares are never written."""
    for a in arrays:
        a.flags.writeable = False
    return arrays


def _heading(here: list[float], there: list[float]) -> float:
    """The heading (radians, clockwise from +y) of the hop from ``here`` to ``there``."""
    return math.atan2(there[0] - here[0], there[1] - here[1])


def _wrap(angle: Any) -> Any:
    """An angle (or array of angles) wrapped to [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _relative(
    direction: NDArray[np.float32], degree: int, heading: float
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Neighbour (heading, elevation, distance) relative to facing ``heading``, and the wrapped heading."""
    geometry = direction.copy()
    turn = geometry[:degree, 0]
    turn -= heading - np.pi
    np.mod(turn, 2 * np.pi, out=turn)
    turn -= np.pi
    return geometry, np.array([_wrap(heading)], np.float32)


def _arrivals(
    direction: NDArray[np.float32], degree: I64, ends: I64, headings: NDArray[np.float64]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """:func:`_relative` for every edge at once: the geometry at ``ends[e]`` facing ``headings[e]``.

    The same float32 operations in the same order, so each row equals ``_relative``'s exactly.
    """
    geometry = direction[ends]
    turn = geometry[:, :, 0]
    turn -= (headings - np.pi).astype(np.float32)[:, None]
    np.mod(turn, np.float32(2 * np.pi), out=turn)
    turn -= np.float32(np.pi)
    turn[np.arange(direction.shape[1])[None, :] >= degree[ends][:, None]] = 0.0  # pads stay 0
    return geometry, _wrap(headings).astype(np.float32)


def build_tables(
    scene: Scene, max_degree: int, max_objects: int, label_index: dict[str, int], room_index: dict[str, int]
) -> SceneTables:
    """The per-scene arrays of :class:`SceneTables`, vectorised over the CSR edges (built once per scene)."""
    g, d = scene.graph, max_degree
    n = g.num_nodes
    # one entry per directed edge (CSR order): from rows[e] to ends[e], slot[e]-th in rows[e]'s list
    ends, indptr = g.indices, g.indptr
    degree_arr = np.diff(indptr)
    rows = np.repeat(np.arange(n), degree_arr)
    slot = np.arange(ends.size) - indptr[rows]
    nbr = np.full((n, d), -1, np.int64)
    nbr[rows, slot] = ends
    nbr_pos = np.zeros((n, d, 3), np.float32)
    nbr_pos[rows, slot] = g.pos[ends]
    delta = g.pos[ends] - g.pos[rows]
    direction = np.zeros((n, d, 3), np.float32)
    direction[rows, slot, 0] = np.arctan2(delta[:, 0], delta[:, 1])
    direction[rows, slot, 1] = np.arctan2(delta[:, 2], np.hypot(delta[:, 0], delta[:, 1]))
    direction[rows, slot, 2] = g.weights
    pos_list, ends_list, ws_list = g.pos.tolist(), ends.tolist(), g.weights.tolist()
    spans = list(zip(indptr[:-1].tolist(), indptr[1:].tolist(), strict=True))
    hop_edge = [dict(zip(ends_list[lo:hi], range(lo, hi), strict=True)) for lo, hi in spans]
    adjacency = [list(zip(ends_list[lo:hi], ws_list[lo:hi], strict=True)) for lo, hi in spans]
    nbr_lists = [ends_list[lo:hi] for lo, hi in spans]
    edge_heading = [_heading(pos_list[i], pos_list[j]) for i, j in zip(rows.tolist(), ends_list, strict=True)]
    edge_length = [math.dist(pos_list[i], pos_list[j]) for i, j in zip(rows.tolist(), ends_list, strict=True)]
    labels, slots, label_dist = label_slots(scene, max_objects, label_index)
    pad = np.where(nbr < 0, n, nbr)
    rooms = np.full(n + 1, -1, np.int64)
    if scene.node_rooms:
        rooms[:n] = [room_index.get(r, -1) for r in scene.node_rooms]
    sets = [frozenset(ends_list[lo:hi]) for lo, hi in spans]
    degree = degree_arr.tolist()
    edge_geometry, wrapped = _arrivals(direction, degree_arr, ends, np.array(edge_heading, np.float64))
    tables = SceneTables(
        neighbours=nbr,
        neighbours_pad=pad,
        neighbour_pos=nbr_pos,
        direction=direction,
        labels=labels,
        slots=slots,
        adjacency=adjacency,
        nbr_lists=nbr_lists,
        nbr_sets=sets,
        degree=degree,
        pos=g.pos.astype(np.float32),
        rooms=rooms,
        label_dist=label_dist,
        named=(labels >= 0).astype(np.int8),
        hop_edge=hop_edge,
        edge_heading=edge_heading,
        edge_length=edge_length,
        edge_view=[],
        static=[None] * n,
    )
    _readonly(*(v for v in (*vars(tables).values(), edge_geometry, wrapped) if isinstance(v, np.ndarray)))
    tables.edge_view = [(edge_geometry[e], wrapped[e : e + 1]) for e in range(len(edge_heading))]
    return tables


def label_slots(scene: Scene, max_objects: int, label_index: dict[str, int]) -> tuple[I64, I64, NDArray[np.float32]]:
    """Label ids, object indices and object distances (m) of the first objects visible from each node."""
    g, o, n = scene.graph, max_objects, scene.graph.num_nodes
    label_of = np.array([label_index.get(ob.name, -1) for ob in scene.objects] + [-1], np.int64)
    xy = np.array(
        [ob.position[:2] if ob.position is not None else (np.nan, np.nan) for ob in scene.objects] + [(np.nan, np.nan)],
        np.float64,
    ).reshape(-1, 2)
    shown = [objs[:o] for objs in scene.visible]
    counts = np.array([ks.size for ks in shown], np.int64)
    ks = np.concatenate(shown) if shown else np.zeros(0, np.int64)
    at = np.repeat(np.arange(n), counts)
    col = np.arange(ks.size) - np.repeat(np.cumsum(counts) - counts, counts)
    labels = np.full((n + 1, o), -1, np.int64)
    labels[at, col] = label_of[ks]
    slots = np.full((n, o), -1, np.int64)
    slots[at, col] = ks
    label_dist = np.full((n + 1, o), -1.0, np.float32)
    far = np.hypot(xy[ks, 0] - g.pos[at, 0], xy[ks, 1] - g.pos[at, 1])
    known = ~np.isnan(far)
    label_dist[at[known], col[known]] = far[known]
    return labels, slots, label_dist
