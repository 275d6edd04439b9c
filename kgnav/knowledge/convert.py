"""Exports of a :class:`KnowledgeGraph`: scipy.sparse, PyG ``Data`` / ``HeteroData``, networkx.

PyG is imported only inside the functions that build PyG objects.

Examples:
    >>> from kgnav.knowledge.builder import GraphBuilder
    >>> b = GraphBuilder(); b.add("cup", "AtLocation", "kitchen", 2.0)
    >>> kg = b.build()
    >>> to_scipy(kg).toarray().tolist()
    [[0.0, 2.0], [0.0, 0.0]]
    >>> from_pyg(to_pyg(kg)).facts("cup") == kg.facts("cup")
    True
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import networkx as nx
import numpy as np
import scipy.sparse as sp

from kgnav.errors import DataFormatError
from kgnav.knowledge.store import KnowledgeGraph

if TYPE_CHECKING:
    from torch_geometric.data import Data, HeteroData

__all__ = ["from_pyg", "to_hetero", "to_networkx", "to_pyg", "to_scipy"]


def to_scipy(kg: KnowledgeGraph, relation: str | None = None) -> sp.csr_matrix:
    """``(N, N)`` head -> tail weights (one relation, or all summed)."""
    sel = np.ones(kg.num_edges, dtype=bool) if relation is None else kg.rel == kg.relation_id(relation)
    return sp.csr_matrix((kg.weight[sel], (kg.head[sel], kg.tail[sel])), shape=(kg.num_entities,) * 2)


def to_pyg(kg: KnowledgeGraph, x: Any = None) -> Data:
    """A PyG ``Data``: directed ``edge_index`` (2, m), ``edge_weight`` (m,), ``edge_type`` (m,).

    Args:
        kg: The graph.
        x: Optional ``(N, F)`` node features (tensor or array).
    """
    import torch
    from torch_geometric.data import Data

    data = Data(
        edge_index=torch.as_tensor(np.stack([kg.head, kg.tail]).astype(np.int64)),
        edge_weight=torch.as_tensor(np.asarray(kg.weight, dtype=np.float32)),
        edge_type=torch.as_tensor(np.asarray(kg.rel, dtype=np.int64)),
        num_nodes=kg.num_entities,
    )
    if x is not None:
        data.x = torch.as_tensor(np.asarray(x)) if not isinstance(x, torch.Tensor) else x
    data.entities = list(kg.entities)
    data.relations = list(kg.relations)
    return data


def from_pyg(data: Data) -> KnowledgeGraph:
    """Inverse of :func:`to_pyg` (needs ``data.entities`` and ``data.relations``)."""
    if not hasattr(data, "entities") or not hasattr(data, "relations"):
        raise DataFormatError("Data lacks .entities / .relations", fix="build it with kgnav.knowledge.convert.to_pyg")
    ei = data.edge_index.cpu().numpy()
    return KnowledgeGraph.from_arrays(
        data.entities,
        data.relations,
        ei[0],
        data.edge_type.cpu().numpy(),
        ei[1],
        data.edge_weight.cpu().numpy().astype(np.float64),
    )


def to_hetero(
    kg: KnowledgeGraph, node_types: Mapping[str, str], default: str = "concept", x: Mapping[str, Any] | None = None
) -> HeteroData:
    """A PyG ``HeteroData`` with typed nodes (``node_types``: label -> type, e.g. object / room).

    Edge types are ``(head type, relation, tail type)``; each node store keeps its ``labels``.
    """
    import torch
    from torch_geometric.data import HeteroData

    types = np.array([node_types.get(e, default) for e in kg.entities], dtype=object)
    local = np.zeros(kg.num_entities, dtype=np.int64)
    out = HeteroData()
    for t in sorted(set(types.tolist())):
        members = np.flatnonzero(types == t)
        local[members] = np.arange(members.size)
        out[t].num_nodes = int(members.size)
        out[t].labels = [kg.entities[i] for i in members]
        if x is not None and t in x:
            out[t].x = torch.as_tensor(np.asarray(x[t]))
    for h_t, r, t_t in sorted(
        {(types[h], kg.relations[r], types[t]) for h, r, t in zip(kg.head, kg.rel, kg.tail, strict=True)}
    ):
        sel = (types[kg.head] == h_t) & (types[kg.tail] == t_t) & (kg.rel == kg.relation_index[r])
        store = out[h_t, r, t_t]
        store.edge_index = torch.as_tensor(np.stack([local[kg.head[sel]], local[kg.tail[sel]]]))
        store.edge_weight = torch.as_tensor(np.asarray(kg.weight[sel], dtype=np.float32))
    return out


def to_networkx(kg: KnowledgeGraph) -> nx.MultiDiGraph[str]:
    """An ``nx.MultiDiGraph`` keyed by label; each edge has ``relation`` (as key) and ``weight``."""
    g: nx.MultiDiGraph[str] = nx.MultiDiGraph()
    g.add_nodes_from(kg.entities)
    ents, rels = kg.entities, kg.relations
    columns = zip(kg.head.tolist(), kg.rel.tolist(), kg.tail.tolist(), kg.weight.tolist(), strict=True)
    for h, r, t, w in columns:
        g.add_edge(ents[h], ents[t], key=rels[r], weight=float(w))
    return g
