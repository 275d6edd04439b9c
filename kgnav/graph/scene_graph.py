"""HSPNav's global scene prior graph (GSP, Sec. III-C) from a top-down semantic map. numpy / scipy only.

Nodes are the connected components (8-connected) of each class on the map's top labels, at least
``min_cells`` cells (50), the largest first, at most ``max_nodes`` (125). A node keeps its class, its centre
— the mode that mean shift reaches from the component's centroid (flat kernel, ``bandwidth`` 0.5 m; one
seed, so one mode: our reading of the paper's "MeanShift" centre) — and ``contour_points`` (20) points of
its boundary, ordered by angle around the centre and resampled evenly along that order.

Two nodes are joined when Visual Genome relates their classes more than 3 times (HSPNav: count > 3; the
shared ``matterport3D_rels.json``, ``{subject: {object: {predicate: count}}}``, in either direction) **and**
their centres are less than ``d_max`` apart: 1.0 m as the paper says, 5.0 m as the authors' code uses
(:data:`GSP_D_MAX_PAPER`, :data:`GSP_D_MAX_CODE`). Distances use the map's true cell size. An edge's
feature is [distance (m), relation count (the strongest predicate's), the embedding of that predicate];
embeddings come from the caller (``embed``), so this layer needs no text encoder.

:func:`node_features` gives each node HSPNav's features: the 300-d embedding of its class
(:class:`kgnav.knowledge.hspnav.CategoryEmbedding`), a one-hot class, its centre and its contour — the
centre relative to a reference point (the robot) and the contour relative to the centre, in metres (our
reading: absolute world coordinates mean nothing across houses).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.ndimage as ndi
from numpy.typing import NDArray

from kgnav.errors import ConfigError

__all__ = ["GSP_D_MAX_CODE", "GSP_D_MAX_PAPER", "GSP_MIN_COUNT", "SceneGraph", "build_scene_graph", "node_features"]

GSP_MIN_COUNT = 3
"""HSPNav Sec. III-C: objects are related when a Visual Genome relation count is greater than 3."""
GSP_D_MAX_PAPER = 1.0
"""HSPNav Sec. III-C: related objects closer than 1.0 m are joined."""
GSP_D_MAX_CODE = 5.0
"""The authors' code (kangjiaxu639/HSPNav) joins related objects closer than 5.0 m."""
EIGHT = np.ones((3, 3), bool)

Relations = Mapping[str, Mapping[str, Mapping[str, float]]]


@dataclass
class SceneGraph:
    """A GSP: node classes, centres (m), contours (m), edges with features.

    Attributes:
        classes: ``(N,)`` class id of each node.
        centres: ``(N, 2)`` world ``(x, y)``.
        contours: ``(N, P, 2)`` boundary points.
        cells: ``(N,)`` component sizes in cells.
        edges: ``(2, E)`` node pairs (both directions).
        edge_attr: ``(E, 2 + D)`` [distance, count, predicate embedding].
        predicates: The strongest predicate of each edge.
    """

    classes: NDArray[np.int64]
    centres: NDArray[np.float64]
    contours: NDArray[np.float64]
    cells: NDArray[np.int64]
    edges: NDArray[np.int64]
    edge_attr: NDArray[np.float32]
    predicates: list[str] = field(default_factory=list)

    @property
    def num_nodes(self) -> int:
        """Node count."""
        return int(self.classes.size)


def _mode(points: NDArray[np.float64], start: NDArray[np.float64], bandwidth: float) -> NDArray[np.float64]:
    centre = start
    limit = bandwidth * bandwidth
    x, y = points[:, 0], points[:, 1]
    for _ in range(20):
        d2 = (x - centre[0]) ** 2 + (y - centre[1]) ** 2
        near = d2 <= limit
        if near.all():  # every point within the window: its mean is where the shift rests
            return np.array([x.mean(), y.mean()])
        if not near.any():
            break
        moved = np.array([x[near].mean(), y[near].mean()])
        if abs(moved[0] - centre[0]) + abs(moved[1] - centre[1]) < 1e-4:
            return moved
        centre = moved
    return centre


def _boundary(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The cells of ``mask`` with an 8-neighbour outside it (its outer ring)."""
    p = np.zeros((mask.shape[0] + 2, mask.shape[1] + 2), bool)
    p[1:-1, 1:-1] = mask
    inner = mask.copy()
    h, w = mask.shape
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            if dr != 1 or dc != 1:
                inner &= p[dr : dr + h, dc : dc + w]
    out: NDArray[np.bool_] = mask & ~inner
    return out


def _contour(
    mask: NDArray[np.bool_], offset: tuple[int, int], centre_rc: NDArray[np.float64], n: int
) -> NDArray[np.float64]:
    r, c = np.nonzero(_boundary(mask))
    rows, cols = r + offset[0] + 0.5, c + offset[1] + 0.5
    order = np.argsort(np.arctan2(rows - centre_rc[0], cols - centre_rc[1]))
    pts = np.stack([rows[order], cols[order]], axis=1)
    steps = np.hypot(*np.diff(pts, axis=0, append=pts[:1]).T)
    along = np.concatenate([[0.0], np.cumsum(steps)[:-1]])
    at = np.linspace(0.0, along[-1] + steps[-1], n, endpoint=False)
    idx = np.clip(np.searchsorted(along, at, side="right") - 1, 0, len(pts) - 1)
    out: NDArray[np.float64] = pts[idx]
    return out


def build_scene_graph(
    labels: NDArray[np.integer], names: Sequence[str], relations: Relations, *, resolution: float = 0.05,
    origin: tuple[float, float] = (0.0, 0.0), d_max: float = GSP_D_MAX_PAPER, min_count: float = GSP_MIN_COUNT,
    min_cells: int = 50, max_nodes: int = 125, contour_points: int = 20, bandwidth: float = 0.5,
    ignore: Sequence[int] = (), aliases: Mapping[str, str] | None = None,
    embed: Callable[[str], NDArray[np.floating]] | None = None,
) -> SceneGraph:  # fmt: skip
    """The GSP of a top-label map ``labels (H, W)`` (``-1`` unknown); see the module docstring.

    Args:
        labels: Class id per cell.
        names: Class name of each id (looked up in ``relations`` through ``aliases``).
        relations: Visual Genome counts ``{subject: {object: {predicate: count}}}``.
        resolution: Metres per cell.
        origin: World ``(x, y)`` of cell (0, 0)'s corner.
        d_max: Largest centre distance of an edge (m).
        min_count: A relation joins two classes when its count exceeds this.
        min_cells: Smallest component kept.
        max_nodes: Most nodes (the largest components).
        contour_points: Boundary points per node.
        bandwidth: Mean-shift radius (m).
        ignore: Class ids that make no node (floor, wall).
        aliases: Class name → the name ``relations`` uses ("dining table" → "table").
        embed: Predicate → embedding (edges carry zeros of width 0 without it).
    """
    if resolution <= 0 or d_max <= 0:
        raise ConfigError("resolution", resolution, fix="a positive cell size and d_max")
    aliases = aliases or {}
    shifted = labels + 1  # 0 = unknown (-1); the map's own integer type
    shifted[labels < 0] = 0
    boxes = ndi.find_objects(shifted)
    total = np.bincount(shifted.ravel(), minlength=len(boxes) + 1)[1:]  # cells per class
    found: list[tuple[int, int, NDArray[np.bool_], tuple[int, int]]] = []  # (cells, class, mask, offset)
    skip = set(ignore)
    for k, box in enumerate(boxes):
        if box is None or k in skip or total[k] < min_cells:  # no component of it can be large enough
            continue
        comp, count = ndi.label(labels[box] == k, structure=EIGHT)
        if count == 0:
            continue
        sizes = np.bincount(comp.ravel())[1:]
        parts = ndi.find_objects(comp)
        for j in np.flatnonzero(sizes >= min_cells):
            part = parts[j]
            assert part is not None
            offset = (box[0].start + part[0].start, box[1].start + part[1].start)
            found.append((int(sizes[j]), k, comp[part] == j + 1, offset))
    found.sort(key=lambda f: -f[0])
    found = found[:max_nodes]
    n = len(found)
    centres = np.zeros((n, 2))
    contours = np.zeros((n, contour_points, 2))
    for i, (_, _, mask, off) in enumerate(found):
        rows, cols = np.nonzero(mask)
        pts = np.stack([rows + off[0] + 0.5, cols + off[1] + 0.5], axis=1) * resolution
        mode_rc = _mode(pts, pts.mean(axis=0), bandwidth) / resolution
        centres[i] = (origin[0] + mode_rc[1] * resolution, origin[1] + mode_rc[0] * resolution)
        ring = _contour(mask, off, mode_rc, contour_points)
        contours[i] = np.stack([origin[0] + ring[:, 1] * resolution, origin[1] + ring[:, 0] * resolution], axis=1)
    classes = np.array([f[1] for f in found], np.int64)
    cells = np.array([f[0] for f in found], np.int64)
    dist = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1)) if n else np.zeros((0, 0))
    close = np.triu(dist < d_max, k=1)
    strongest: dict[tuple[int, int], tuple[str, float] | None] = {}

    def relation(ca: int, cb: int) -> tuple[str, float] | None:
        """The strongest predicate between two classes in either direction, if its count exceeds min_count."""
        if (ca, cb) not in strongest:
            na, nb = aliases.get(names[ca], names[ca]), aliases.get(names[cb], names[cb])
            counts = {**relations.get(na, {}).get(nb, {})}
            for p, c in relations.get(nb, {}).get(na, {}).items():
                counts[p] = max(counts.get(p, 0.0), c)
            hit = max(counts.items(), key=lambda kv: kv[1]) if counts else None
            strongest[(ca, cb)] = strongest[(cb, ca)] = (hit[0], float(hit[1])) if hit and hit[1] > min_count else None
        return strongest[(ca, cb)]

    src, dst, attrs, preds = [], [], [], []
    width = 0
    vectors: dict[str, NDArray[np.float32]] = {}
    for a, b in zip(*np.nonzero(close), strict=True):  # only pairs close enough are looked up
        hit = relation(int(classes[a]), int(classes[b]))
        if hit is None:
            continue
        pred, count = hit
        if pred not in vectors:
            vectors[pred] = np.asarray(embed(pred), np.float32) if embed is not None else np.zeros(0, np.float32)
        vec = vectors[pred]
        width = vec.size
        row = np.concatenate([[dist[a, b], count], vec]).astype(np.float32)
        for u, v in ((a, b), (b, a)):
            src.append(int(u))
            dst.append(int(v))
            attrs.append(row)
            preds.append(pred)
    edges = np.array([src, dst], np.int64).reshape(2, -1)
    edge_attr = np.array(attrs, np.float32).reshape(len(attrs), 2 + width)
    return SceneGraph(classes, centres, contours, cells, edges, edge_attr, preds)


def node_features(
    graph: SceneGraph, names: Sequence[str], embed: Callable[[str], NDArray[np.floating]],
    relative_to: tuple[float, float] = (0.0, 0.0),
) -> NDArray[np.float32]:  # fmt: skip
    """``(N, D + C + 2 + 2P)``: class embedding, one-hot class (C = ``len(names)``), centre, contour."""
    n, c = graph.num_nodes, len(names)
    if n == 0:
        width = len(np.asarray(embed(names[0]))) if names else 0
        return np.zeros((0, width + c + 2 + 2 * graph.contours.shape[1]), np.float32)
    vectors = {k: np.asarray(embed(names[k]), np.float32) for k in set(graph.classes.tolist())}
    emb = np.stack([vectors[k] for k in graph.classes.tolist()])
    one_hot = np.zeros((n, c), np.float32)
    one_hot[np.arange(n), graph.classes] = 1.0
    centre = graph.centres - np.asarray(relative_to, np.float64)
    contour = (graph.contours - graph.centres[:, None, :]).reshape(n, -1)
    return np.concatenate([emb, one_hot, centre, contour], axis=1).astype(np.float32)
