"""HSPNav's global scene prior graph (GSP, Sec. III-C) from a top-down semantic map. numpy / scipy only.

Nodes are the connected components (8-connected) of each class on the map's top labels, at least
``min_cells`` cells (50), the largest first, at most ``max_nodes`` (125). A node keeps its class, its centre
— the mode that mean shift reaches from the component's centroid (flat kernel, ``bandwidth`` 0.5 m; one
seed, so one mode: our reading of the paper's "MeanShift" centre) — and ``contour_points`` (20) points of
its boundary, ordered by angle around the centre (ties in row-major order) and resampled evenly along that
order. The map is read once: one sort groups every class's cells; the components of every class come from
one connected-components pass over those cells alone (objects cover a few per cent of a map), boundary
cells are tested at those cells only, and all nodes' centres and contours are computed together.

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
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from kgnav.errors import ConfigError

__all__ = ["GSP_D_MAX_CODE", "GSP_D_MAX_PAPER", "GSP_MIN_COUNT", "SceneGraph", "build_scene_graph", "node_features"]

GSP_MIN_COUNT = 3
"""HSPNav Sec. III-C: objects are related when a Visual Genome relation count is greater than 3."""
GSP_D_MAX_PAPER = 1.0
"""HSPNav Sec. III-C: related objects closer than 1.0 m are joined."""
GSP_D_MAX_CODE = 5.0
"""The authors' code (kangjiaxu639/HSPNav) joins related objects closer than 5.0 m."""
FORWARD = ((0, 1), (1, -1), (1, 0), (1, 1))
"""Half of the 8-neighbourhood (row, column steps): every neighbouring pair of cells is one of these once."""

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


def _mode(
    ys: NDArray[np.float64],
    xs: NDArray[np.float64],
    start: NDArray[np.float64],
    bandwidth: float,
) -> NDArray[np.float64]:
    """Flat-kernel mean shift of the points ``(ys, xs)`` from ``start`` (at most 20 shifts).

    The points come row by row (``ys`` ascending), so each shift tests only the rows within the window
    (and a margin that no rounding crosses): the points it keeps, their order and so their means are those
    of the whole set's test.
    """
    cy, cx = float(start[0]), float(start[1])
    limit = bandwidth * bandwidth
    reach = bandwidth * (1.0 + 1e-9)  # a point in no row within this is outside the window
    n = ys.size
    d, e = np.empty(n), np.empty(n)
    for _ in range(20):
        lo, hi = np.searchsorted(ys, (cy - reach, cy + reach)).tolist()
        y, x, dy, dx = ys[lo:hi], xs[lo:hi], d[: hi - lo], e[: hi - lo]
        np.subtract(y, cy, out=dy)
        np.multiply(dy, dy, out=dy)
        np.subtract(x, cx, out=dx)
        np.multiply(dx, dx, out=dx)
        near = np.add(dy, dx, out=dy) <= limit
        inside = int(np.count_nonzero(near))
        if inside == n:  # every point within the window: its mean is where the shift rests
            return np.array([ys.mean(), xs.mean()])
        if inside == 0:
            break
        # np.mean's own arithmetic (the sum, then one division by the count), without its overhead.
        my, mx = float(np.add.reduce(y[near])) / inside, float(np.add.reduce(x[near])) / inside
        if abs(my - cy) + abs(mx - cx) < 1e-4:
            return np.array([my, mx])
        cy, cx = my, mx
    return np.array([cy, cx])


def _components(
    values: NDArray[np.integer],
    cells: NDArray[np.int64],
    width: int,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Each cell's 8-connected component of equal value, and each component's first cell (in ``cells``).

    Components are numbered in the order of their first cell. ``values`` is a map's cells in rows of ``width``;
    ``cells`` are flat indices into it, grouped by value and row-major inside one, holding every cell of each
    value they hold. The same components as ``scipy.ndimage.label`` with a 3 x 3 structure on each value's mask,
    from the cells alone: each row's runs of equal value are joined to the runs of the next row that they touch
    (overlapping or diagonal), and ``connected_components`` merges the runs (far fewer than the cells).
    """
    m = cells.size
    if m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    r, q = np.divmod(cells, width)
    v = values[cells].astype(np.int64)
    cont = np.zeros(m, bool)  # a cell that continues the run of the cell before it
    cont[1:] = (v[1:] == v[:-1]) & (r[1:] == r[:-1]) & (q[1:] == q[:-1] + 1)
    start = np.flatnonzero(~cont)
    run_of = np.cumsum(~cont) - 1
    q0, q1 = q[start], q[np.append(start[1:], m) - 1]
    # Runs in (value, row, first column) order: a key that sorts alike, and the same key on the last column.
    row_key = (v[start] * (values.size // width + 2) + r[start]) * (width + 2)
    below = row_key + (width + 2)  # the next row's key of the same value
    lo = np.searchsorted(row_key + q1, below + q0 - 1)  # the first run there that ends at or after q0 - 1
    hi = np.searchsorted(row_key + q0, below + q1 + 1, side="right")  # ... past the last that starts by q1 + 1
    counts = np.maximum(hi - lo, 0)
    src = np.repeat(np.arange(start.size), counts)
    dst = lo[src] + np.arange(src.size) - np.repeat(np.cumsum(counts) - counts, counts)
    graph = coo_matrix((np.ones(src.size, bool), (src, dst)), shape=(start.size, start.size))
    count, comp = connected_components(graph, directed=False)
    _, first = np.unique(comp, return_index=True)  # each component's first run
    order = np.argsort(first)
    rank = np.empty(count, np.int64)
    rank[order] = np.arange(count)
    return rank[comp][run_of], start[first[order]]


def _on_boundary(values: NDArray[np.integer], cells: NDArray[np.int64], width: int) -> NDArray[np.bool_]:
    """Whether each of ``cells`` (flat indices) has an 8-neighbour of another value, or lies on the map's edge.

    For the cells of one class, this is the class mask less its binary erosion (3 x 3, outside counted as
    not the class), tested at those cells only.
    """
    if cells.size == 0:
        return np.zeros(0, bool)
    height = values.size // width
    r, q = np.divmod(cells, width)
    out: NDArray[np.bool_] = (r == 0) | (r == height - 1) | (q == 0) | (q == width - 1)
    inner = np.flatnonzero(~out)
    at = cells[inner]
    mine = values[at]
    hit = np.zeros(inner.size, bool)
    for dr, dq in FORWARD:
        for step in (dr * width + dq, -(dr * width + dq)):
            hit |= values[at + step] != mine
    out[inner] = hit
    return out


def _contours(
    rows: NDArray[np.floating],
    cols: NDArray[np.floating],
    node: NDArray[np.int64],
    centres_rc: NDArray[np.float64],
    n: int,
) -> NDArray[np.float64]:
    """``(N, n, 2)`` contour points (row, col) of every node at once.

    ``rows``, ``cols`` are the boundary cells' centres and ``node`` their node; every node has one at least.
    A node's points are ordered by angle around its centre (ties in their row-major order) and walked as a
    closed polyline; the contour is ``n`` points evenly spaced along it, each the last boundary point at or
    before its arc length.
    """
    # Rounded so that points at one angle tie exactly whatever the centre's last bits (a non-convex node has
    # points at one angle at several radii; their order must not hang on float noise).
    angle = np.round(np.arctan2(rows - centres_rc[node, 0], cols - centres_rc[node, 1]), 9)
    order = np.lexsort((angle, node))
    pts = np.stack([rows[order], cols[order]], axis=1)
    node = node[order]
    counts = np.bincount(node, minlength=len(centres_rc))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    nxt = np.arange(1, len(pts) + 1)
    nxt[starts + counts - 1] = starts  # the last point of a node closes its loop
    steps = np.hypot(*(pts[nxt] - pts).T)
    # Arc length before each point, node by node from zero (a padded row per node: the same sums as one
    # np.cumsum per node, so ties between a point and a resampling position resolve alike).
    slot = np.arange(len(pts)) - starts[node]
    padded = np.zeros((len(counts), int(counts.max())))
    padded[node, slot] = steps
    run = np.cumsum(padded, axis=1)
    along = np.concatenate([np.zeros((len(counts), 1)), run[:, :-1]], axis=1)[node, slot]
    total = run[np.arange(len(counts)), counts - 1]
    at = np.arange(n) * (total / n)[:, None]  # np.linspace(0, total, n, endpoint=False), every node
    out = np.empty((len(centres_rc), n, 2))
    for i, (s, c) in enumerate(zip(starts.tolist(), counts.tolist(), strict=True)):
        idx = np.clip(np.searchsorted(along[s : s + c], at[i], side="right") - 1, 0, c - 1)
        out[i] = pts[s + idx]
    return out


def build_scene_graph(
    labels: NDArray[np.integer],
    names: Sequence[str],
    relations: Relations,
    *,
    resolution: float = 0.05,
    origin: tuple[float, float] = (0.0, 0.0),
    d_max: float = GSP_D_MAX_PAPER,
    min_count: float = GSP_MIN_COUNT,
    min_cells: int = 50,
    max_nodes: int = 125,
    contour_points: int = 20,
    bandwidth: float = 0.5,
    ignore: Sequence[int] = (),
    aliases: Mapping[str, str] | None = None,
    embed: Callable[[str], NDArray[np.floating]] | None = None,
) -> SceneGraph:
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
    np.maximum(shifted, 0, out=shifted)
    skip = set(ignore)
    # The cells of every class that can make a node (enough cells, not ignored), grouped by class and
    # row-major inside one: one pass over the map, then every class's components from those cells.
    values = shifted.ravel()
    named = np.ones(int(values.max()) + 1 if values.size else 1, bool)
    named[0] = False
    named[[k + 1 for k in skip if 0 <= k + 1 < named.size]] = False
    low = int(np.flatnonzero(~named)[-1]) + 1  # every value from here on is named (floor, wall: 0, 1)
    cells = np.flatnonzero(values >= low if not named[:low].any() else named[values])
    cells = cells[np.argsort(values[cells], kind="stable")]
    wanted = np.bincount(values[cells], minlength=named.size) >= min_cells  # else no component is big enough
    cells = cells[wanted[values[cells]]]  # by class, row-major inside one
    cols = shifted.shape[1]
    comp, first = _components(values, cells, cols)
    sizes = np.bincount(comp, minlength=first.size)
    # Components come in class order, row-major inside a class; those of min_cells are kept, the largest
    # first (a stable sort: ties keep that order), at most max_nodes.
    big = np.flatnonzero(sizes >= min_cells)
    kept = big[np.argsort(-sizes[big], kind="stable")][:max_nodes]
    n = kept.size
    node_of = np.full(first.size, -1, np.int64)
    node_of[kept] = np.arange(n)
    classes = values[cells[first[kept]]].astype(np.int64) - 1
    node = node_of[comp]
    node_cells = cells[node >= 0]  # every kept node's cells, by class and row-major inside one
    node = node[node >= 0]
    centres = np.zeros((n, 2))
    contours = np.zeros((n, contour_points, 2))
    if n:
        r, q = np.divmod(node_cells, cols)
        edge = _on_boundary(values, node_cells, cols)  # an 8-neighbour of another class, or the map's edge
        ring = node[edge], r[edge] + 0.5, q[edge] + 0.5
        order = np.argsort(node, kind="stable")  # group by node, row-major inside a node
        node, ys, xs = node[order], (r[order] + 0.5) * resolution, (q[order] + 0.5) * resolution
        counts = np.bincount(node, minlength=n)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        mean = np.stack([np.bincount(node, ys, n), np.bincount(node, xs, n)], axis=1) / counts[:, None]
        far = np.maximum.reduceat((ys - mean[node, 0]) ** 2 + (xs - mean[node, 1]) ** 2, starts)
        modes = mean.copy()
        for big_node in np.flatnonzero(far > bandwidth * bandwidth):  # only these can leave their centroid
            cut = slice(starts[big_node], starts[big_node] + counts[big_node])
            modes[big_node] = _mode(ys[cut], xs[cut], mean[big_node], bandwidth)
        mode_rc = modes / resolution
        centres = np.stack([origin[0] + modes[:, 1], origin[1] + modes[:, 0]], axis=1)
        points = _contours(ring[1], ring[2], ring[0], mode_rc, contour_points)
        contours = np.stack([origin[0] + points[..., 1] * resolution, origin[1] + points[..., 0] * resolution], -1)
    cells = sizes[kept].astype(np.int64)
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
    graph: SceneGraph,
    names: Sequence[str],
    embed: Callable[[str], NDArray[np.floating]],
    relative_to: tuple[float, float] = (0.0, 0.0),
) -> NDArray[np.float32]:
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
