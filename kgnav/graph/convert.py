"""Explicit conversions between :class:`NavGraph` and networkx, scipy.sparse and PyG.

Each pair of functions round-trips: ids, positions, edge lengths and 1-D node attributes survive.
PyG is imported only inside :func:`to_pyg` / :func:`from_pyg`, so this module stays torch-free.

Examples:
    >>> import numpy as np
    >>> from kgnav.graph import NavGraph
    >>> g = NavGraph.from_edges(["a", "b"], np.eye(2, 3), [("a", "b")])
    >>> nxg = to_networkx(g)
    >>> sorted(nxg.edges(data="weight"))[0][:2]
    ('a', 'b')
    >>> from_networkx(nxg).distance("a", "b") == g.distance("a", "b")
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import networkx as nx
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from kgnav.errors import DataFormatError
from kgnav.graph.navgraph import NavGraph

if TYPE_CHECKING:
    from torch_geometric.data import Data

__all__ = ["from_networkx", "from_pyg", "from_scipy", "to_networkx", "to_pyg", "to_scipy"]


def to_networkx(graph: NavGraph) -> nx.Graph[str]:
    """An ``nx.Graph`` keyed by node id, with ``pos`` and 1-D attributes on nodes, ``weight`` on edges."""
    out: nx.Graph[str] = nx.Graph(name=graph.name)
    one_d = {k: v for k, v in graph.attrs.items() if v.ndim == 1}
    for i, node in enumerate(graph.ids):
        data: dict[str, Any] = {"pos": tuple(float(x) for x in graph.pos[i])}
        data.update({k: v[i].item() for k, v in one_d.items()})
        out.add_node(node, **data)
    pairs, w = graph.edge_array()
    out.add_weighted_edges_from((graph.ids[u], graph.ids[v], float(x)) for (u, v), x in zip(pairs, w, strict=True))
    return out


def from_networkx(g: nx.Graph[Any], pos: str = "pos", weight: str = "weight", name: str | None = None) -> NavGraph:
    """A :class:`NavGraph` from an undirected networkx graph.

    Args:
        g: Nodes may carry ``pos`` (2 or 3 numbers) and scalar attributes; edges may carry ``weight``.
        pos: Node attribute holding positions (zeros when absent).
        weight: Edge attribute holding lengths (Euclidean between positions when absent).
        name: Graph name; ``g.graph["name"]`` by default.
    """
    if g.is_directed():
        raise DataFormatError("expected an undirected graph", fix="convert with g.to_undirected()")
    ids = [str(v) for v in g.nodes]
    coords = np.zeros((len(ids), 3))
    for i, (_, data) in enumerate(g.nodes(data=True)):
        if pos in data:
            p = np.asarray(data[pos], dtype=np.float64).reshape(-1)
            coords[i, : p.size] = p[:3]
    index = {v: i for i, v in enumerate(g.nodes)}
    pairs = np.array([(index[u], index[v]) for u, v in g.edges], dtype=np.int64).reshape(-1, 2)
    weights = None
    if g.number_of_edges() and all(weight in d for _, _, d in g.edges(data=True)):
        weights = np.array([d[weight] for _, _, d in g.edges(data=True)], dtype=np.float64)
    keys = set.intersection(*(set(d) for _, d in g.nodes(data=True))) - {pos} if len(g) else set()
    attrs = {k: np.array([d[k] for _, d in g.nodes(data=True)]) for k in sorted(keys)}
    return NavGraph.from_edges(ids, coords, pairs, weights=weights, attrs=attrs, name=name or g.graph.get("name", ""))


def to_scipy(graph: NavGraph) -> sp.csr_matrix:
    """The symmetric weighted adjacency as a fresh ``csr_matrix`` (edge lengths as data)."""
    return graph.adjacency.copy()


def from_scipy(matrix: Any, ids: Sequence[str], pos: ArrayLike, name: str = "") -> NavGraph:
    """A :class:`NavGraph` from a symmetric sparse adjacency whose data are edge lengths."""
    coo = sp.coo_matrix(matrix)
    if coo.shape != (len(ids), len(ids)):
        raise DataFormatError(f"adjacency shape {coo.shape} does not match {len(ids)} ids")
    if (abs(coo - coo.T) > 1e-12).nnz:
        raise DataFormatError("adjacency is not symmetric", fix="use (A + A.T) / 2 or A.maximum(A.T)")
    keep = coo.row < coo.col
    pairs = np.stack([coo.row[keep], coo.col[keep]], axis=1).astype(np.int64)
    return NavGraph.from_edges(ids, pos, pairs, weights=coo.data[keep], name=name)


def to_pyg(graph: NavGraph) -> Data:
    """A PyG ``Data`` with both directions of every edge.

    Shapes:
        - ``edge_index``: ``(2, 2m)`` long
        - ``edge_attr``: ``(2m, 1)`` edge length
        - ``pos``: ``(n, 3)``
        - 1-D node attributes become ``(n,)`` tensors of the same name; ``node_ids`` is a list.
    """
    import torch
    from torch_geometric.data import Data

    rows = np.repeat(np.arange(graph.num_nodes), np.diff(graph.indptr))
    data = Data(
        edge_index=torch.as_tensor(np.stack([rows, graph.indices]), dtype=torch.long),
        edge_attr=torch.as_tensor(graph.weights.copy(), dtype=torch.float64).unsqueeze(1),
        pos=torch.as_tensor(graph.pos.copy(), dtype=torch.float64),
        num_nodes=graph.num_nodes,
    )
    data.node_ids = list(graph.ids)
    for key, value in graph.attrs.items():
        if value.ndim == 1 and np.issubdtype(value.dtype, np.number):
            data[key] = torch.as_tensor(value.copy())
    return data


def from_pyg(data: Data, ids: Sequence[str] | None = None, name: str = "") -> NavGraph:
    """A :class:`NavGraph` from a PyG ``Data`` made by :func:`to_pyg` (or any with symmetric edges)."""
    n = int(data.num_nodes or 0)
    node_ids = list(ids if ids is not None else getattr(data, "node_ids", [str(i) for i in range(n)]))
    ei = data.edge_index.cpu().numpy()
    keep = ei[0] < ei[1]
    weights = None
    if data.edge_attr is not None:
        weights = data.edge_attr.detach().cpu().numpy().reshape(ei.shape[1], -1)[:, 0][keep] if ei.shape[1] else None
    pos = data.pos.detach().cpu().numpy() if data.pos is not None else np.zeros((n, 3))
    if pos.shape[1] < 3:
        pos = np.pad(pos, ((0, 0), (0, 3 - pos.shape[1])))
    return NavGraph.from_edges(node_ids, pos, ei[:, keep].T.astype(np.int64), weights=weights, name=name)
