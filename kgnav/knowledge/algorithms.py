"""Algorithms over a :class:`~kgnav.knowledge.store.KnowledgeGraph`, as free functions taking it first.

k-hop neighbourhoods, the strongest relation path between two concepts (Dijkstra on 1 / weight),
induced sub-graphs (AKCR-AH's per-step sampling) and weighted random walks. The graph's methods of the
same names call these.

Examples:
    >>> from kgnav.knowledge.builder import GraphBuilder
    >>> b = GraphBuilder()
    >>> b.add("cup", "AtLocation", "kitchen", 2.0)
    >>> b.add("kitchen", "PartOf", "house", 1.0)
    >>> kg = b.build()
    >>> k_hop(kg, "cup", 2), [f.tail for f in relation_path(kg, "cup", "house")]
    (['cup', 'kitchen', 'house'], ['kitchen', 'house'])
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Sequence

import numpy as np

from kgnav.errors import NoPathError

from .store import FactList, KnowledgeGraph

__all__ = ["induced_subgraph", "k_hop", "random_walks", "relation_path"]


def k_hop(kg: KnowledgeGraph, term: str, hops: int = 1, relation: str | None = None) -> list[str]:
    """Labels within ``hops`` of an entity (either direction), the entity first, then by distance."""
    r = kg.relation_id(relation) if relation is not None else None
    start = kg.entity_id(term)
    seen = np.zeros(kg.num_entities, dtype=bool)
    seen[start] = True
    order = [np.array([start])]
    frontier = order[0]
    for _ in range(hops):
        if frontier.size == 0:
            break
        reached = np.unique(kg.expand(frontier, r))
        frontier = reached[~seen[reached]]
        seen[frontier] = True
        order.append(frontier)
    return [kg.entities[e] for e in np.concatenate(order).tolist()]


def relation_path(kg: KnowledgeGraph, source: str, target: str, relations: Sequence[str] | None = None) -> FactList:
    """The strongest chain of facts between two concepts (either direction).

    Edge cost is ``1 / weight`` (Dijkstra), so heavier facts make shorter paths.

    Raises:
        NoPathError: If the concepts are not connected (through the allowed relations).
    """
    allowed = {kg.relation_id(r) for r in relations} if relations else None
    s, t = kg.entity_id(source), kg.entity_id(target)
    best = {s: 0.0}
    back: dict[int, int] = {}
    heap = [(0.0, s)]
    while heap:
        cost, u = heapq.heappop(heap)
        if u == t:
            break
        if cost > best[u]:
            continue
        for e in kg.incident(u):
            if allowed is not None and int(kg.rel[e]) not in allowed:
                continue
            v = int(kg.tail[e]) if int(kg.head[e]) == u else int(kg.head[e])
            c = cost + 1.0 / max(float(kg.weight[e]), 1e-9)
            if c < best.get(v, np.inf):
                best[v], back[v] = c, int(e)
                heapq.heappush(heap, (c, v))
    if t not in best:
        raise NoPathError(source, target, where="the knowledge graph")
    edges = []
    node = t
    while node != s:
        e = back[node]
        edges.append(e)
        node = int(kg.head[e]) if int(kg.tail[e]) == node else int(kg.tail[e])
    return kg.facts_of(edges[::-1])


def induced_subgraph(
    kg: KnowledgeGraph, concepts: Iterable[str], relations: Sequence[str] | None = None
) -> KnowledgeGraph:
    """The graph induced by a set of concepts (and relations): AKCR-AH's per-step sampling."""
    ids = np.array(sorted({kg.entity_id(c) for c in concepts}), dtype=np.int64)
    member = np.zeros(kg.num_entities, dtype=bool)
    member[ids] = True
    keep = member[kg.head] & member[kg.tail]
    if relations:
        keep &= np.isin(kg.rel, [kg.relation_id(r) for r in relations])
    local = np.full(kg.num_entities, -1, dtype=np.int64)
    local[ids] = np.arange(ids.size)
    attrs = {k: v[ids] for k, v in kg.attrs.items()}
    return KnowledgeGraph.from_arrays(
        [kg.entities[i] for i in ids],
        kg.relations,
        local[kg.head[keep]],
        kg.rel[keep],
        local[kg.tail[keep]],
        kg.weight[keep],
        attrs=attrs,
        aliases=kg.aliases,
    )


def random_walks(
    kg: KnowledgeGraph, start: str, length: int, n: int = 1, seed: int | None = None, weighted: bool = True
) -> list[list[str]]:
    """``n`` random walks of up to ``length`` steps over out-edges (weight-proportional by default)."""
    rng = np.random.default_rng(seed)
    s = kg.entity_id(start)
    walks = []
    for _ in range(n):
        walk = [s]
        for _ in range(length):
            lo, hi = int(kg.out_indptr[walk[-1]]), int(kg.out_indptr[walk[-1] + 1])
            if lo == hi:
                break
            w = kg.weight[lo:hi]
            p = w / w.sum() if weighted and w.sum() > 0 else None
            walk.append(int(kg.tail[lo + rng.choice(hi - lo, p=p)]))
        walks.append([kg.entities[e] for e in walk])
    return walks
