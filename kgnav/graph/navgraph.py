"""``NavGraph``: an undirected, weighted navigation graph over string node ids.

A ``NavGraph`` holds data and answers cheap questions; it never changes after construction. Node ids
(viewpoint ids, cell names) map to dense indices ``0..n-1``; positions are ``(n, 3)`` metres; edges are
a symmetric CSR adjacency whose weights are edge lengths (Euclidean by default). All-pairs distances and
predecessors are computed once, on first use, with ``scipy.sparse.csgraph`` (see
``benchmarks/bench_shortest_paths.py`` for the measured choice).

Examples:
    >>> import numpy as np
    >>> g = NavGraph.from_edges(["a", "b", "c"], np.array([[0, 0, 0], [3, 4, 0], [3, 8, 0.]]),
    ...                         [("a", "b"), ("b", "c")])
    >>> g.distance("a", "c")
    9.0
    >>> g.shortest_path("a", "c")
    ['a', 'b', 'c']
    >>> g.subgraph(["b", "c"]).ids
    ['b', 'c']
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from functools import cached_property
from typing import Literal, TypeVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csgraph

from kgnav.errors import DataFormatError, NodeNotFound, NoPathError

__all__ = ["NavGraph", "NavGraphView", "PathMethod"]

PathMethod = Literal["D", "FW", "auto"]
_NO_PRED = -9999  # scipy.sparse.csgraph's marker for "no predecessor"
FW_MAX_NODES = 400
"""Largest graph for which ``all_pairs("auto")`` uses Floyd-Warshall rather than Dijkstra."""


_A = TypeVar("_A", bound=np.ndarray)  # type: ignore[type-arg]


def _readonly(array: _A) -> _A:
    array.setflags(write=False)
    return array


class NavGraph:
    """An immutable undirected weighted graph with positions and per-node attributes.

    Args:
        ids: Node ids, unique strings; their order fixes the dense indices.
        pos: ``(n, 3)`` node positions in metres.
        indptr: CSR row pointers, ``(n + 1,)``.
        indices: CSR column indices; the adjacency must be symmetric.
        weights: CSR edge lengths, positive.
        attrs: Optional per-node arrays whose first dimension is ``n`` (height, room label, features).
        name: A name for messages (the scan id, for Matterport3D graphs).
        meta: Free-form facts about the source (file, record count), never used in computation.

    Use :meth:`from_edges` unless you already hold a CSR matrix.
    """

    def __init__(
        self,
        ids: Sequence[str],
        pos: ArrayLike,
        indptr: ArrayLike,
        indices: ArrayLike,
        weights: ArrayLike,
        attrs: Mapping[str, ArrayLike] | None = None,
        name: str = "",
        meta: Mapping[str, object] | None = None,
    ) -> None:
        self.name = name
        self.meta: dict[str, object] = dict(meta or {})
        self.ids: list[str] = list(ids)
        self.index_of: dict[str, int] = {node: i for i, node in enumerate(self.ids)}
        n = len(self.ids)
        if len(self.index_of) != n:
            raise DataFormatError(f"duplicate node ids in graph {name!r}", fix="give every node one id")
        self.pos: NDArray[np.float64] = _readonly(np.asarray(pos, dtype=np.float64).reshape(n, 3))
        self.indptr: NDArray[np.int64] = _readonly(np.asarray(indptr, dtype=np.int64))
        self.indices: NDArray[np.int64] = _readonly(np.asarray(indices, dtype=np.int64))
        self.weights: NDArray[np.float64] = _readonly(np.asarray(weights, dtype=np.float64))
        self.attrs: dict[str, NDArray[np.generic]] = {}
        for key, value in (attrs or {}).items():
            arr = np.asarray(value)
            if arr.shape[:1] != (n,):
                raise DataFormatError(
                    f"node attribute {key!r} has shape {arr.shape}; expected first dimension {n}",
                    fix="give one value per node",
                )
            self.attrs[key] = _readonly(arr)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_edges(
        cls,
        ids: Sequence[str],
        pos: ArrayLike,
        edges: Iterable[tuple[str, str]] | NDArray[np.integer],
        weights: ArrayLike | None = None,
        attrs: Mapping[str, ArrayLike] | None = None,
        name: str = "",
        meta: Mapping[str, object] | None = None,
    ) -> NavGraph:
        """Build a graph from an undirected edge list.

        Args:
            ids: Node ids.
            pos: ``(n, 3)`` positions in metres.
            edges: Pairs of node ids, or an ``(m, 2)`` integer array of indices. Each undirected edge
                once; repeats are merged (first weight kept), self loops are rejected.
            weights: ``(m,)`` edge lengths; Euclidean distance between positions when omitted.
            attrs: Per-node attributes.
            name: Graph name for messages.
            meta: Facts about the source.
        """
        ids = list(ids)
        index_of = {node: i for i, node in enumerate(ids)}
        pos_arr = np.asarray(pos, dtype=np.float64).reshape(len(ids), 3)
        pairs = _edge_indices(edges, index_of, name)
        if weights is None:
            w = np.linalg.norm(pos_arr[pairs[:, 0]] - pos_arr[pairs[:, 1]], axis=1)
        else:
            w = np.asarray(weights, dtype=np.float64).reshape(-1)
            if w.shape[0] != pairs.shape[0]:
                raise DataFormatError(f"{w.shape[0]} weights for {pairs.shape[0]} edges", fix="one weight per edge")
        if np.any(pairs[:, 0] == pairs[:, 1]):
            bad = int(np.flatnonzero(pairs[:, 0] == pairs[:, 1])[0])
            raise DataFormatError(f"self loop on node {ids[pairs[bad, 0]]!r}", fix="remove the edge")
        if w.size and not (np.all(np.isfinite(w)) and np.all(w > 0)):
            bad = int(np.flatnonzero(~(np.isfinite(w) & (w > 0)))[0])
            raise DataFormatError(
                f"edge {ids[pairs[bad, 0]]!r}-{ids[pairs[bad, 1]]!r} has length {w[bad]!r}",
                fix="edge lengths must be finite and positive (move coincident nodes apart or merge them)",
            )
        matrix = _symmetric_csr(pairs, w, len(ids))
        return cls(ids, pos_arr, matrix.indptr, matrix.indices, matrix.data, attrs=attrs, name=name, meta=meta)

    # ------------------------------------------------------------------ cheap questions
    @property
    def num_nodes(self) -> int:
        """Number of nodes."""
        return len(self.ids)

    @property
    def num_edges(self) -> int:
        """Number of undirected edges."""
        return int(self.indices.shape[0] // 2)

    def __len__(self) -> int:
        return len(self.ids)

    def __contains__(self, node: object) -> bool:
        return node in self.index_of

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return f"NavGraph{label}(nodes={self.num_nodes}, edges={self.num_edges})"

    def index(self, node: str) -> int:
        """Dense index of ``node``.

        Raises:
            NodeNotFound: If the id is not in the graph.
        """
        try:
            return self.index_of[node]
        except KeyError:
            raise NodeNotFound(node, where=self._where()) from None

    def indices_of(self, nodes: Iterable[str]) -> NDArray[np.int64]:
        """Dense indices of several nodes, in order."""
        return np.fromiter((self.index(v) for v in nodes), dtype=np.int64)

    def neighbors(self, node: str) -> list[str]:
        """Ids of the nodes adjacent to ``node``."""
        i = self.index(node)
        return [self.ids[j] for j in self.indices[self.indptr[i] : self.indptr[i + 1]]]

    def neighbor_indices(self, i: int) -> NDArray[np.int64]:
        """Dense indices adjacent to dense index ``i`` (a view into the CSR arrays)."""
        return self.indices[self.indptr[i] : self.indptr[i + 1]]

    def degree(self) -> NDArray[np.int64]:
        """Degree of every node."""
        return np.diff(self.indptr)

    def has_edge(self, u: str, v: str) -> bool:
        """Whether ``u`` and ``v`` are adjacent."""
        i, j = self.index(u), self.index(v)
        return bool(np.any(self.neighbor_indices(i) == j))

    def edge_array(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Each undirected edge once: ``(m, 2)`` indices with ``u < v`` and their ``(m,)`` lengths."""
        rows = np.repeat(np.arange(self.num_nodes, dtype=np.int64), np.diff(self.indptr))
        keep = rows < self.indices
        return np.stack([rows[keep], self.indices[keep]], axis=1), self.weights[keep]

    @cached_property
    def adjacency(self) -> sp.csr_matrix:
        """The symmetric weighted adjacency as a read-only ``scipy.sparse.csr_matrix`` (shares memory)."""
        return sp.csr_matrix((self.weights, self.indices, self.indptr), shape=(self.num_nodes,) * 2)

    # ------------------------------------------------------------------ shortest paths
    def all_pairs(self, method: PathMethod = "auto") -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        """All-pairs distances and predecessors, computed once and cached.

        Args:
            method: ``"D"`` (Dijkstra from every source), ``"FW"`` (Floyd-Warshall), or ``"auto"``:
                Floyd-Warshall up to :data:`FW_MAX_NODES` nodes (faster on Matterport3D-sized graphs,
                whose cubic cost is small), Dijkstra above (see ``benchmarks/bench_shortest_paths.py``).

        Returns:
            ``(dist, pred)``: ``dist[i, j]`` is the length of a shortest path (``inf`` when unreachable),
            ``pred[i, j]`` the node before ``j`` on a shortest path from ``i`` (``-9999`` for none).
        """
        cached: tuple[NDArray[np.float64], NDArray[np.int32]] | None = self.__dict__.get("_all_pairs")
        if cached is None:
            algo = ("FW" if self.num_nodes <= FW_MAX_NODES else "D") if method == "auto" else method
            dist, pred = csgraph.shortest_path(self.adjacency, method=algo, directed=False, return_predecessors=True)
            cached = (_readonly(dist), _readonly(pred.astype(np.int32, copy=False)))
            self.__dict__["_all_pairs"] = cached
        return cached

    @property
    def distances(self) -> NDArray[np.float64]:
        """``(n, n)`` shortest-path lengths (computed on first use)."""
        return self.all_pairs()[0]

    @property
    def predecessors(self) -> NDArray[np.int32]:
        """``(n, n)`` predecessor matrix matching :attr:`distances`."""
        return self.all_pairs()[1]

    def distance(self, u: str, v: str) -> float:
        """Shortest-path length between two nodes (``inf`` when unreachable)."""
        return float(self.distances[self.index(u), self.index(v)])

    def shortest_path_indices(self, i: int, j: int) -> list[int]:
        """A shortest path between dense indices, both ends included.

        Raises:
            NoPathError: If ``j`` is unreachable from ``i``.
        """
        pred = self.predecessors[i]
        if i != j and pred[j] == _NO_PRED:
            raise NoPathError(self.ids[i], self.ids[j], where=self._where())
        path = [j]
        while path[-1] != i:
            path.append(int(pred[path[-1]]))
        return path[::-1]

    def shortest_path(self, u: str, v: str) -> list[str]:
        """A shortest path between two node ids, both ends included."""
        return [self.ids[k] for k in self.shortest_path_indices(self.index(u), self.index(v))]

    def path_length(self, nodes: Sequence[str]) -> float:
        """Sum of edge lengths along ``nodes``; consecutive repeats add nothing.

        Raises:
            DataFormatError: If two consecutive distinct nodes are not adjacent.
        """
        idx = self.indices_of(nodes)
        total = 0.0
        for step, (a, b) in enumerate(zip(idx[:-1], idx[1:], strict=True), start=1):
            if a == b:
                continue
            row = slice(self.indptr[a], self.indptr[a + 1])
            hit = np.flatnonzero(self.indices[row] == b)
            if hit.size == 0:
                raise DataFormatError(
                    f"step {step} moves from {self.ids[a]!r} to {self.ids[b]!r}, which are not adjacent",
                    source=self.name or None,
                    fix="insert the intermediate viewpoints (graph.shortest_path gives them)",
                )
            total += float(self.weights[row][hit[0]])
        return total

    # ------------------------------------------------------------------ neighbourhoods and parts
    def k_hop(self, node: str, k: int) -> list[str]:
        """Ids within ``k`` hops of ``node`` (itself included), in index order."""
        return [self.ids[i] for i in self.k_hop_indices(self.index(node), k)]

    def k_hop_indices(self, i: int, k: int) -> NDArray[np.int64]:
        """Dense indices within ``k`` hops of index ``i``, sorted."""
        seen = np.zeros(self.num_nodes, dtype=bool)
        seen[i] = True
        frontier = np.array([i], dtype=np.int64)
        for _ in range(k):
            if frontier.size == 0:
                break
            nxt = np.concatenate([self.neighbor_indices(int(f)) for f in frontier])
            nxt = np.unique(nxt[~seen[nxt]])
            seen[nxt] = True
            frontier = nxt
        return np.flatnonzero(seen)

    def components(self) -> list[list[str]]:
        """Connected components as lists of ids, largest first (ties by first index)."""
        count, labels = csgraph.connected_components(self.adjacency, directed=False)
        groups = [np.flatnonzero(labels == c) for c in range(count)]
        groups.sort(key=lambda g: (-g.size, int(g[0])))
        return [[self.ids[i] for i in g] for g in groups]

    def subgraph(self, nodes: Iterable[str] | NDArray[np.integer]) -> NavGraphView:
        """A view over the sub-graph induced by ``nodes`` (ids or dense indices); copies nothing."""
        if isinstance(nodes, np.ndarray) and np.issubdtype(nodes.dtype, np.integer):
            idx = nodes
        else:
            idx = self.indices_of(nodes)
        return NavGraphView(self, idx)

    def _where(self) -> str:
        return f"graph {self.name!r}" if self.name else "the graph"


class NavGraphView:
    """The sub-graph of a :class:`NavGraph` induced by a node set, as an index view.

    The view keeps a reference to its parent and a sorted array of member indices; it copies none of
    the parent's arrays. Distances are the parent's (paths may leave the view, as on a zone of G_t);
    :meth:`to_navgraph` materialises the induced graph when its own metric is wanted.

    Args:
        parent: The graph viewed.
        nodes: Dense indices of the member nodes (any order, repeats ignored).
    """

    def __init__(self, parent: NavGraph, nodes: ArrayLike) -> None:
        idx = np.unique(np.asarray(nodes, dtype=np.int64))
        if idx.size and (idx[0] < 0 or idx[-1] >= parent.num_nodes):
            raise NodeNotFound(int(idx[0] if idx[0] < 0 else idx[-1]), where=parent._where())
        self.parent = parent
        self.nodes: NDArray[np.int64] = _readonly(idx)

    def __len__(self) -> int:
        return int(self.nodes.size)

    def __contains__(self, node: object) -> bool:
        i = self.parent.index_of.get(node) if isinstance(node, str) else None
        return i is not None and bool(self.mask[i])

    def __repr__(self) -> str:
        return f"NavGraphView(nodes={len(self)}, parent={self.parent!r})"

    @property
    def ids(self) -> list[str]:
        """Member ids, in the parent's index order."""
        return [self.parent.ids[i] for i in self.nodes]

    @property
    def mask(self) -> NDArray[np.bool_]:
        """Boolean membership over the parent's nodes."""
        m = np.zeros(self.parent.num_nodes, dtype=bool)
        m[self.nodes] = True
        return m

    def edge_array(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Edges with both ends in the view, as parent indices ``(m, 2)`` and lengths ``(m,)``."""
        pairs, w = self.parent.edge_array()
        m = self.mask
        keep = m[pairs[:, 0]] & m[pairs[:, 1]]
        return pairs[keep], w[keep]

    @property
    def num_edges(self) -> int:
        """Number of undirected edges inside the view."""
        return int(self.edge_array()[0].shape[0])

    def distances(self) -> NDArray[np.float64]:
        """``(k, k)`` parent shortest-path distances between members."""
        return self.parent.distances[np.ix_(self.nodes, self.nodes)]

    def to_navgraph(self) -> NavGraph:
        """The induced sub-graph as an independent :class:`NavGraph`."""
        pairs, w = self.edge_array()
        local = np.full(self.parent.num_nodes, -1, dtype=np.int64)
        local[self.nodes] = np.arange(self.nodes.size)
        attrs = {k: v[self.nodes] for k, v in self.parent.attrs.items() if v.ndim == 1}
        return NavGraph.from_edges(
            self.ids, self.parent.pos[self.nodes], local[pairs], weights=w, attrs=attrs, name=self.parent.name
        )


def _edge_indices(
    edges: Iterable[tuple[str, str]] | NDArray[np.integer], index_of: Mapping[str, int], name: str
) -> NDArray[np.int64]:
    if isinstance(edges, np.ndarray) and np.issubdtype(edges.dtype, np.integer):
        pairs = edges.astype(np.int64).reshape(-1, 2)
        if pairs.size and (pairs.min() < 0 or pairs.max() >= len(index_of)):
            raise DataFormatError(
                f"edge index out of range [0, {len(index_of)})", source=name or None, fix="check the edge array"
            )
        return pairs
    out = []
    for u, v in edges:
        for end in (u, v):
            if end not in index_of:
                raise NodeNotFound(end, where=f"edge ({u!r}, {v!r})", fix="add the node before its edges")
        out.append((index_of[u], index_of[v]))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def _symmetric_csr(pairs: NDArray[np.int64], w: NDArray[np.float64], n: int) -> sp.csr_matrix:
    lo = np.minimum(pairs[:, 0], pairs[:, 1])
    hi = np.maximum(pairs[:, 0], pairs[:, 1])
    key = lo * n + hi
    _, first = np.unique(key, return_index=True)  # merge repeated edges, keeping the first weight
    lo, hi, w = lo[first], hi[first], w[first]
    rows = np.concatenate([lo, hi])
    cols = np.concatenate([hi, lo])
    matrix = sp.csr_matrix((np.concatenate([w, w]), (rows, cols)), shape=(n, n))
    matrix.sort_indices()
    return matrix
