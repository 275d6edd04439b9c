"""``KnowledgeGraph``: weighted triples with interned ids in CSR arrays, indexed both ways.

Entities and relations are interned to dense integer ids. Edges are stored sorted by
``(head, relation, -weight)``, so the facts of an entity under one relation are one contiguous,
heaviest-first slice; three more permutations index edges by ``(head, -weight)``, ``(tail, relation,
-weight)`` and ``(tail, -weight)``. A query is a ``searchsorted`` and a slice: microseconds, whatever
the entity's degree.

Entities are keyed by label (``"dining table"``); labels of languages other than English carry a
``@lang`` suffix (``"prueba@es"``) so that no two languages collide. Queries take labels, passed
through the graph's alias map first.

Duplicate ``(head, relation, tail)`` edges are merged by one rule: the heaviest weight is kept and the
provenance of every merged row is kept (sources unioned); :attr:`KnowledgeGraph.merged` counts them.

Examples:
    >>> from kgnav.knowledge.builder import GraphBuilder
    >>> b = GraphBuilder()
    >>> b.add("cup", "AtLocation", "kitchen", 2.0)
    >>> b.add("cup", "AtLocation", "cupboard", 1.0)
    >>> b.add("cup", "AtLocation", "kitchen", 3.0)   # duplicate: merged, max weight kept
    >>> kg = b.build()
    >>> kg.merged, [(f.tail, f.weight) for f in kg.facts("cup", relation="AtLocation")]
    (1, [('kitchen', 3.0), ('cupboard', 1.0)])
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError, NodeNotFound
from kgnav.knowledge.aliases import AliasMap

from .provenance import ArrowStrings, Provenance

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["ArrowStrings", "Direction", "Fact", "FactList", "KnowledgeGraph", "Provenance"]

Direction = Literal["out", "in", "both"]
I32 = NDArray[np.int32]


class Fact(NamedTuple):
    """One weighted triple, by label."""

    head: str
    relation: str
    tail: str
    weight: float


class FactList(list[Fact]):
    """A list of facts that converts to a table."""

    def to_pandas(self) -> pd.DataFrame:
        """The facts as a DataFrame with columns head, relation, tail, weight."""
        import pandas as pd

        return pd.DataFrame(list(self), columns=list(Fact._fields))

    def to_json(self) -> list[dict[str, object]]:
        """The facts as JSON-ready dicts."""
        return [f._asdict() for f in self]


class KnowledgeGraph:
    """Immutable weighted triples over interned entities and relations.

    Build one with :class:`GraphBuilder`, a loader (:func:`kgnav.knowledge.load`) or
    :meth:`from_arrays`; save and reopen it with :mod:`kgnav.knowledge.persist`.
    """

    def __init__(
        self,
        entities: Sequence[str],
        relations: Sequence[str],
        arrays: dict[str, NDArray[np.generic]],
        *,
        attrs: dict[str, NDArray[np.object_]] | None = None,
        provenance: Provenance | None = None,
        aliases: AliasMap | None = None,
        merged: int = 0,
    ) -> None:
        self.entities = list(entities)
        self.relations = list(relations)
        self.head: I32 = arrays["head"]  # type: ignore[assignment]
        self.rel: I32 = arrays["rel"]  # type: ignore[assignment]
        self.tail: I32 = arrays["tail"]  # type: ignore[assignment]
        self.weight: NDArray[np.float64] = arrays["weight"]  # type: ignore[assignment]
        self.out_indptr: NDArray[np.int64] = arrays["out_indptr"]  # type: ignore[assignment]
        self.in_indptr: NDArray[np.int64] = arrays["in_indptr"]  # type: ignore[assignment]
        self.out_by_weight: I32 = arrays["out_by_weight"]  # type: ignore[assignment]
        self.in_by_rel: I32 = arrays["in_by_rel"]  # type: ignore[assignment]
        self.in_by_weight: I32 = arrays["in_by_weight"]  # type: ignore[assignment]
        self.attrs = attrs or {}
        self.provenance = provenance
        self.aliases = aliases or AliasMap()
        self.merged = merged
        self._entity_index: dict[str, int] | None = None
        self.relation_index = {r: i for i, r in enumerate(self.relations)}

    @classmethod
    def from_arrays(
        cls,
        entities: Sequence[str],
        relations: Sequence[str],
        head: NDArray[np.integer],
        rel: NDArray[np.integer],
        tail: NDArray[np.integer],
        weight: NDArray[np.floating],
        weight_order: NDArray[np.integer] | None = None,
        **kwargs: object,
    ) -> KnowledgeGraph:
        """Index de-duplicated edge arrays (sorting them by ``(head, relation, -weight)``).

        ``weight_order``, when the caller has it, is a heaviest-first order of the given edges; it
        spares the one float sort the four indexes share.
        """
        n = len(entities)
        n_rel = max(len(relations), 1)
        by_weight = np.argsort(-weight, kind="stable") if weight_order is None else weight_order
        rank = np.empty(len(by_weight), dtype=np.int64)
        rank[by_weight] = np.arange(len(by_weight))  # each edge's place in the heaviest-first order
        order = _then_by(head.astype(np.int64) * n_rel + rel, rank)
        head, rel, tail, weight = head[order], rel[order], tail[order], weight[order]
        rank = rank[order]
        prov = kwargs.get("provenance")
        if isinstance(prov, Provenance):
            kwargs["provenance"] = prov.take(order)
        arrays = {
            "head": head.astype(np.int32),
            "rel": rel.astype(np.int32),
            "tail": tail.astype(np.int32),
            "weight": weight.astype(np.float64),
            "out_indptr": _indptr(head, n),
            "in_indptr": _indptr(tail, n),
            **_secondary_orders(head, rel, tail, rank, n_rel),
        }
        return cls(entities, relations, arrays, **kwargs)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ vocabulary
    @property
    def entity_index(self) -> dict[str, int]:
        """Label -> entity id (built on first use, so reopening a store stays fast)."""
        if self._entity_index is None:
            self._entity_index = {e: i for i, e in enumerate(self.entities)}
        return self._entity_index

    @property
    def num_entities(self) -> int:
        """Number of entities."""
        return len(self.entities)

    @property
    def num_edges(self) -> int:
        """Number of (merged) edges."""
        return int(self.head.shape[0])

    def __len__(self) -> int:
        return self.num_edges

    def __contains__(self, term: object) -> bool:
        return isinstance(term, str) and self._lookup(term) is not None

    def __repr__(self) -> str:
        return f"KnowledgeGraph(entities={self.num_entities}, relations={len(self.relations)}, edges={self.num_edges})"

    def stats(self) -> dict[str, int]:
        """Counts: ``entities``, ``relations``, ``edges``, ``merged``."""
        return {
            "entities": self.num_entities,
            "relations": len(self.relations),
            "edges": self.num_edges,
            "merged": self.merged,
        }

    def _lookup(self, term: str) -> int | None:
        index = self.entity_index
        found = index.get(term)
        if found is None:
            found = index.get(self.aliases.canonical(term))
        return found

    def entity_id(self, term: str) -> int:
        """Entity id of a label (aliases applied).

        Raises:
            NodeNotFound: If no entity has that label.
        """
        found = self._lookup(term)
        if found is None:
            raise NodeNotFound(term, where="the knowledge graph", fix="query an entity label (kg.entities)")
        return found

    def relation_id(self, name: str) -> int:
        """Relation id of a short name (aliases applied).

        Raises:
            NodeNotFound: If the relation is unknown; the message lists the known ones.
        """
        rid = self.relation_index.get(name, self.relation_index.get(self.aliases.canonical_relation(name)))
        if rid is None:
            raise NodeNotFound(name, where="the relations", fix=f"use one of {', '.join(self.relations)}")
        return rid

    # ------------------------------------------------------------------ queries
    def edge_ids(
        self, term: str, relation: str | None = None, direction: Direction = "out", min_weight: float | None = None
    ) -> NDArray[np.int32]:
        """Edge ids of an entity's facts, heaviest first (per direction)."""
        if direction == "both":
            out = self.edge_ids(term, relation, "out", min_weight)
            inc = self.edge_ids(term, relation, "in", min_weight)
            both = np.concatenate([out, inc])
            return both[np.argsort(-self.weight[both], kind="stable")]
        if direction not in ("out", "in"):
            raise ConfigError("direction", direction, fix="use 'out', 'in' or 'both'")
        e = self.entity_id(term)
        indptr = self.out_indptr if direction == "out" else self.in_indptr
        lo, hi = int(indptr[e]), int(indptr[e + 1])
        if relation is None:
            ids = (self.out_by_weight if direction == "out" else self.in_by_weight)[lo:hi]
        else:
            r = self.relation_id(relation)
            if direction == "out":
                rels = self.rel[lo:hi]
                a, b = np.searchsorted(rels, [r, r + 1])
                ids = np.arange(lo + a, lo + b, dtype=np.int32)
            else:
                perm = self.in_by_rel[lo:hi]
                rels = self.rel[perm]
                a, b = np.searchsorted(rels, [r, r + 1])
                ids = perm[a:b]
        if min_weight is not None:
            w = self.weight[ids]
            ids = ids[: int(np.searchsorted(-w, -min_weight, side="right"))]
        return ids

    def facts(
        self,
        term: str,
        relation: str | None = None,
        direction: Direction = "out",
        min_weight: float | None = None,
        top: int | None = None,
    ) -> FactList:
        """An entity's facts, heaviest first.

        Args:
            term: Entity label (aliases applied).
            relation: Only this relation (short name), if given.
            direction: ``"out"`` (entity is the head), ``"in"`` (the tail) or ``"both"``.
            min_weight: Only facts at least this heavy.
            top: At most this many.
        """
        ids = self.edge_ids(term, relation, direction, min_weight)
        return self.facts_of(ids[:top] if top is not None else ids)

    def top_k(self, term: str, k: int = 5, relation: str | None = None, direction: Direction = "out") -> FactList:
        """The ``k`` heaviest facts of an entity (AKCR-AH takes the top 5 per detected object)."""
        return self.facts(term, relation, direction, top=k)

    def facts_of(self, edge_ids: Iterable[int] | NDArray[np.integer]) -> FactList:
        """Facts for edge ids."""
        ents, rels = self.entities, self.relations
        return FactList(
            Fact(ents[self.head[e]], rels[self.rel[e]], ents[self.tail[e]], float(self.weight[e])) for e in edge_ids
        )

    def neighbors(self, e: int, relation: int | None = None) -> NDArray[np.int32]:
        """Entity ids adjacent to entity id ``e`` in either direction (with repeats)."""
        return self.expand(np.array([e]), relation)

    def expand(self, frontier: NDArray[np.integer], relation: int | None = None) -> NDArray[np.int32]:
        """Every entity adjacent (either direction) to some entity of ``frontier``, with repeats."""
        out_edges = _ranges(self.out_indptr[frontier], self.out_indptr[frontier + 1])
        in_edges = self.in_by_rel[_ranges(self.in_indptr[frontier], self.in_indptr[frontier + 1])]
        if relation is not None:
            out_edges = out_edges[self.rel[out_edges] == relation]
            in_edges = in_edges[self.rel[in_edges] == relation]
        return np.concatenate([self.tail[out_edges], self.head[in_edges]])

    def neighborhood(self, term: str, hops: int = 1, relation: str | None = None) -> list[str]:
        """Labels within ``hops`` of an entity (either direction); :func:`kgnav.knowledge.algorithms.k_hop`."""
        from .algorithms import k_hop

        return k_hop(self, term, hops, relation)

    def relation_path(self, source: str, target: str, relations: Sequence[str] | None = None) -> FactList:
        """The strongest chain of facts between two concepts; :func:`kgnav.knowledge.algorithms.relation_path`."""
        from .algorithms import relation_path

        return relation_path(self, source, target, relations)

    def incident(self, u: int) -> Iterator[int]:
        """Edge ids touching entity id ``u`` (out-edges, then in-edges)."""
        yield from range(int(self.out_indptr[u]), int(self.out_indptr[u + 1]))
        yield from self.in_by_rel[int(self.in_indptr[u]) : int(self.in_indptr[u + 1])].tolist()

    def subgraph(self, concepts: Iterable[str], relations: Sequence[str] | None = None) -> KnowledgeGraph:
        """The graph induced by a set of concepts; :func:`kgnav.knowledge.algorithms.induced_subgraph`."""
        from .algorithms import induced_subgraph

        return induced_subgraph(self, concepts, relations)

    def random_walks(
        self, start: str, length: int, n: int = 1, seed: int | None = None, weighted: bool = True
    ) -> list[list[str]]:
        """Random walks over out-edges; :func:`kgnav.knowledge.algorithms.random_walks`."""
        from .algorithms import random_walks

        return random_walks(self, start, length, n, seed, weighted)


def _secondary_orders(
    head: NDArray[np.integer], rel: NDArray[np.integer], tail: NDArray[np.integer], rank: NDArray[np.int64], n_rel: int
) -> dict[str, NDArray[np.int32]]:
    """The three permutations besides the edge order, sorted on two threads (numpy's sort drops the GIL)."""
    keys = {"out_by_weight": head, "in_by_rel": tail.astype(np.int64) * n_rel + rel, "in_by_weight": tail}
    if len(head) < 100_000:
        return {name: _then_by(key, rank).astype(np.int32) for name, key in keys.items()}
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(_then_by, key, rank) for name, key in keys.items()}
        return {name: f.result().astype(np.int32) for name, f in futures.items()}


def _then_by(key: NDArray[np.integer], rank: NDArray[np.int64]) -> NDArray[np.int64]:
    """Indices sorting by ``key``, ties broken by ``rank`` (each row's place in another order).

    ``key * n + rank`` is unique per row, so numpy's fast unstable sort gives the result of a stable
    two-key sort; computing the weight order once and ranking by it saves a float sort per index.
    """
    n = len(key)
    top = int(key.max()) + 1 if n else 1
    if top >= (1 << 62) // max(n, 1):  # the composite key would overflow: two-key stable sort
        return np.lexsort((rank, key)).astype(np.int64)
    out: NDArray[np.int64] = np.argsort(key.astype(np.int64) * n + rank)
    return out


def _ranges(starts: NDArray[np.integer], stops: NDArray[np.integer]) -> NDArray[np.int64]:
    """The concatenation of ``arange(start, stop)`` for each pair, without a Python loop."""
    lengths = (stops - starts).astype(np.int64)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(starts.astype(np.int64) - np.cumsum(lengths) + lengths, lengths)
    return offsets + np.arange(total, dtype=np.int64)


def _indptr(index: NDArray[np.integer], n: int) -> NDArray[np.int64]:
    counts = np.bincount(index, minlength=n) if index.size else np.zeros(n, dtype=np.int64)
    out = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=out[1:])
    return out
