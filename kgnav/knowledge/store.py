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
    >>> b = GraphBuilder()
    >>> b.add("cup", "AtLocation", "kitchen", 2.0)
    >>> b.add("cup", "AtLocation", "cupboard", 1.0)
    >>> b.add("cup", "AtLocation", "kitchen", 3.0)   # duplicate: merged, max weight kept
    >>> kg = b.build()
    >>> kg.merged, [(f.tail, f.weight) for f in kg.facts("cup", relation="AtLocation")]
    (1, [('kitchen', 3.0), ('cupboard', 1.0)])
"""

from __future__ import annotations

import heapq
import itertools
from array import array
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, overload

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError, NodeNotFound, NoPathError
from kgnav.knowledge.aliases import AliasMap

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Direction", "Fact", "FactList", "GraphBuilder", "KnowledgeGraph"]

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


@dataclass
class Provenance:
    """Per-edge provenance, kept beside the edge arrays and never read by queries.

    The source records stay as they were read (one per input row, in Arrow buffers for large files);
    each edge points at the row it kept, so reordering edges never copies the records.

    Attributes:
        datasets: Dataset names (``/d/conceptnet/4/en``); a code in ``dataset`` indexes it (-1: none).
        dataset: ``(rows,)`` int16 code per input row.
        info: Per input row, the source's own record (ConceptNet's JSON column: sources, license,
            surface text); ``""`` when the source gave none.
        rows: ``(m,)`` the input row behind each edge.
        merged: For an edge that merged duplicates, keyed by its row: the records of all merged rows,
            joined by newlines.
    """

    datasets: list[str]
    dataset: NDArray[np.int16]
    info: Sequence[str]
    rows: NDArray[np.int64]
    merged: dict[int, str] = field(default_factory=dict)

    def take(self, order: NDArray[np.integer]) -> Provenance:
        """The provenance of edges ``order`` (a permutation or subset), in that order."""
        return Provenance(self.datasets, self.dataset, self.info, self.rows[order], self.merged)

    def record(self, edge: int) -> str:
        """The source records behind one edge, newline-joined when duplicates were merged."""
        row = int(self.rows[edge])
        return self.merged.get(row, self.info[row])

    def of(self, edge: int) -> dict[str, object]:
        """Provenance of one edge: its dataset and the raw records merged into it."""
        code = int(self.dataset[int(self.rows[edge])])
        text = self.record(edge)
        return {"dataset": self.datasets[code] if code >= 0 else None, "records": text.split("\n") if text else []}


class ArrowStrings(Sequence[str]):
    """A read-only sequence of strings held in an Arrow array (compact; no Python objects per item)."""

    def __init__(self, array: Any) -> None:
        self.array = array

    def __len__(self) -> int:
        return len(self.array)

    @overload
    def __getitem__(self, i: int) -> str: ...
    @overload
    def __getitem__(self, i: slice) -> list[str]: ...
    def __getitem__(self, i: int | slice) -> str | list[str]:
        if isinstance(i, slice):
            return [x or "" for x in self.array[i].to_pylist()]
        value = self.array[i].as_py()
        return value if value is not None else ""


def _take_strings(info: Sequence[str], order: NDArray[np.integer]) -> Sequence[str]:
    if isinstance(info, ArrowStrings):
        import pyarrow as pa

        return ArrowStrings(info.array.take(pa.array(np.asarray(order, dtype=np.int64))))
    return [info[int(i)] for i in order]


def _key(label: str, lang: str) -> str:
    return label if lang in ("en", "") else f"{label}@{lang}"


@dataclass
class GraphBuilder:
    """Collects triples (interning labels as they come) and builds a :class:`KnowledgeGraph`.

    Args:
        aliases: Alias map applied to every label as it is added.
        provenance: Keep per-edge provenance (dataset and raw source record).
    """

    aliases: AliasMap = field(default_factory=AliasMap)
    provenance: bool = True
    entity_index: dict[str, int] = field(default_factory=dict)
    relation_index: dict[str, int] = field(default_factory=dict)
    pos: dict[int, str] = field(default_factory=dict)
    sense: dict[int, str] = field(default_factory=dict)
    skipped: int = 0

    def __post_init__(self) -> None:
        self._head = array("i")
        self._rel = array("i")
        self._tail = array("i")
        self._weight = array("d")
        self._lang = array("h")  # language code per entity id (codes index _lang_names)
        self._lang_names: dict[str, int] = {"": 0}
        self._dataset = array("h")  # dataset code per source row
        self._info: list[str] = []  # source rows added one by one, since the last Arrow chunk
        self._info_chunks: list[Any] = []  # Arrow string arrays and closed row lists, in order
        self._info_base = 0  # source rows in the closed chunks
        self._edge_rows = array("q")  # per edge: its source row
        self._datasets: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self._head)

    def entity(self, label: str, lang: str = "", pos: str = "", sense: str = "") -> int:
        """Intern an entity (after aliasing) and return its id."""
        key = _key(self.aliases.canonical(label), lang)
        idx = self.entity_index.get(key)
        if idx is None:
            idx = self.entity_index[key] = len(self.entity_index)
            self._lang.append(self._lang_names.setdefault(lang, len(self._lang_names)))
            if pos:
                self.pos[idx] = pos
            if sense:
                self.sense[idx] = sense
        return idx

    def intern_keys(self, keys: Sequence[str], langs: Any, pos: Any, sense: Any) -> NDArray[np.int64]:
        """Intern entity keys (label, or ``label@lang``) at once.

        ``langs`` / ``pos`` / ``sense`` are aligned Arrow string arrays, recorded as attributes of the
        entities that are new.
        """
        index = self.entity_index
        before = len(index)
        setdefault = index.setdefault
        ids = np.fromiter((setdefault(k, len(index)) for k in keys), dtype=np.int64, count=len(keys))
        new = np.flatnonzero(ids >= before)
        if new.size:
            import pyarrow as pa
            import pyarrow.compute as pc

            created, first = np.unique(ids[new], return_index=True)  # in creation order
            take = pa.array(new[first])
            names = langs.take(take)
            encoded = pc.dictionary_encode(names)
            table = np.array(
                [self._lang_names.setdefault(x or "", len(self._lang_names)) for x in encoded.dictionary.to_pylist()],
                dtype=np.int8,
            )
            codes = table[pc.fill_null(encoded.indices, 0).to_numpy(zero_copy_only=False)]
            self._lang.frombytes(codes.astype(np.int16).tobytes())
            for target, values in ((self.pos, pos), (self.sense, sense)):
                column = values.take(take)
                present = np.flatnonzero(
                    pc.fill_null(pc.greater(pc.utf8_length(column), 0), False).to_numpy(zero_copy_only=False)
                )
                if present.size:
                    target.update(
                        zip(created[present].tolist(), column.take(pa.array(present)).to_pylist(), strict=True)
                    )
        return ids

    def dataset_code(self, name: str | None) -> int:
        """The int16 code of a dataset name (-1 for none)."""
        return self._datasets.setdefault(name, len(self._datasets)) if name else -1

    def extend(
        self,
        heads: NDArray[np.integer],
        rels: NDArray[np.integer],
        tails: NDArray[np.integer],
        weights: NDArray[np.floating],
        datasets: NDArray[np.integer] | None = None,
        info: Any = None,
        info_rows: NDArray[np.integer] | None = None,
    ) -> None:
        """Append many edges at once.

        Args:
            heads: Head entity ids, one per edge (likewise ``rels``, ``tails``, ``weights``).
            rels: Relation ids.
            tails: Tail entity ids.
            weights: Weights.
            datasets: Dataset code per source row of ``info``.
            info: The source rows' records (an Arrow string array), when provenance is kept.
            info_rows: Per edge, its row in ``info`` (``arange`` by default).
        """
        self._head.frombytes(np.ascontiguousarray(heads, dtype=np.int32).tobytes())
        self._rel.frombytes(np.ascontiguousarray(rels, dtype=np.int32).tobytes())
        self._tail.frombytes(np.ascontiguousarray(tails, dtype=np.int32).tobytes())
        self._weight.frombytes(np.ascontiguousarray(weights, dtype=np.float64).tobytes())
        if self.provenance:
            if info is None:
                info = [""] * len(heads)
            codes = datasets if datasets is not None else np.full(len(info), -1)
            self._dataset.frombytes(np.ascontiguousarray(codes, dtype=np.int16).tobytes())
            if self._info:
                self._info_chunks.append(self._info)
                self._info_base += len(self._info)
                self._info = []
            rows = np.arange(len(heads)) if info_rows is None else np.asarray(info_rows)
            self._edge_rows.frombytes((rows.astype(np.int64) + self._info_base).tobytes())
            self._info_chunks.append(info)
            self._info_base += len(info)

    def relation(self, name: str) -> int:
        """Intern a relation (after relation aliasing) and return its id."""
        key = self.aliases.canonical_relation(name)
        idx = self.relation_index.get(key)
        if idx is None:
            idx = self.relation_index[key] = len(self.relation_index)
        return idx

    def add_ids(self, head: int, rel: int, tail: int, weight: float, dataset: str = "", info: str = "") -> None:
        """Append an edge between interned ids."""
        self._head.append(head)
        self._rel.append(rel)
        self._tail.append(tail)
        self._weight.append(weight)
        if self.provenance:
            self._dataset.append(self._datasets.setdefault(dataset, len(self._datasets)) if dataset else -1)
            self._edge_rows.append(self._info_base + len(self._info))
            self._info.append(info)

    def appender(self) -> Callable[[int, int, int, float, str, str], None]:
        """A fast ``add_ids`` for loaders' inner loops (bound appends, no attribute lookups)."""
        heads, rels, tails, weights = self._head.append, self._rel.append, self._tail.append, self._weight.append
        if not self.provenance:

            def add_plain(h: int, r: int, t: int, w: float, dataset: str, info: str) -> None:
                heads(h)
                rels(r)
                tails(t)
                weights(w)

            return add_plain
        codes, datasets, rows = self._datasets, self._dataset.append, self._edge_rows.append
        info_list, base = self._info, self._info_base

        def add_full(h: int, r: int, t: int, w: float, dataset: str, info: str) -> None:
            heads(h)
            rels(r)
            tails(t)
            weights(w)
            datasets(codes.setdefault(dataset, len(codes)) if dataset else -1)
            rows(base + len(info_list))
            info_list.append(info)

        return add_full

    def add(self, head: str, relation: str, tail: str, weight: float = 1.0, dataset: str = "", info: str = "") -> None:
        """Append an edge between labels."""
        self.add_ids(self.entity(head), self.relation(relation), self.entity(tail), weight, dataset, info)

    def build(self) -> KnowledgeGraph:
        """Merge duplicates (max weight, provenance unioned) and index the edges."""
        n_ent = len(self.entity_index)
        # views, not copies: every array below is a fresh result of indexing them
        head = np.frombuffer(self._head, dtype=np.int32)
        rel = np.frombuffer(self._rel, dtype=np.int32)
        tail = np.frombuffer(self._tail, dtype=np.int32)
        weight = np.frombuffer(self._weight, dtype=np.float64)
        n_rel = max(len(self.relation_index), 1)
        key = (head.astype(np.int64) * n_rel + rel) * max(n_ent, 1) + tail
        order, first = _duplicate_groups(key, weight)
        keep = order[first]  # the heaviest row of each (head, rel, tail)
        merged = int(order.size - keep.size)
        provenance = None
        if self.provenance:
            provenance = self._merged_provenance(order, first, keep)
        entities = list(self.entity_index)
        attrs = {
            name: np.array([table.get(i, "") for i in range(n_ent)], dtype=object)
            for name, table in (("pos", self.pos), ("sense", self.sense))
            if table
        }
        lang_codes = np.frombuffer(self._lang, dtype=np.int16)
        if lang_codes.any():
            attrs["lang"] = np.array(list(self._lang_names), dtype=object)[lang_codes]
        return KnowledgeGraph.from_arrays(
            entities,
            list(self.relation_index),
            head[keep],
            rel[keep],
            tail[keep],
            weight[keep],
            attrs=attrs,
            provenance=provenance,
            aliases=self.aliases,
            merged=merged,
        )

    def _all_info(self) -> Sequence[str]:
        """Every row's record in edge order: a plain list, or Arrow strings once Arrow chunks exist."""
        chunks = [*self._info_chunks, self._info] if self._info else list(self._info_chunks)
        if all(isinstance(c, list) for c in chunks):
            return [x for c in chunks for x in c]
        import pyarrow as pa

        arrays = []
        for c in chunks:
            if isinstance(c, list):
                arrays.append(pa.array(c, type=pa.string()))
            else:
                arrays.extend(c.chunks if isinstance(c, pa.ChunkedArray) else [c])
        return ArrowStrings(pa.chunked_array(arrays, type=pa.string()))

    def _merged_provenance(
        self, order: NDArray[np.int64], first: NDArray[np.bool_], keep: NDArray[np.int64]
    ) -> Provenance:
        dataset = np.frombuffer(self._dataset, dtype=np.int16).copy()
        source_row = np.frombuffer(self._edge_rows, dtype=np.int64)
        everything = self._all_info()
        merged: dict[int, str] = {}
        if not first.all():  # union the records of each merged group, in weight order, without repeats
            group = np.cumsum(first) - 1
            size = np.bincount(group)
            multi = size[group] > 1
            members_rows = source_row[order[multi]]
            texts = _take_strings(everything, members_rows)[:]
            for _, members in itertools.groupby(
                zip(group[multi].tolist(), members_rows.tolist(), texts, strict=True), key=lambda x: x[0]
            ):
                rows = list(members)
                merged[rows[0][1]] = "\n".join(dict.fromkeys(t for _, _, t in rows if t))
        return Provenance(list(self._datasets), dataset, everything, source_row[keep].copy(), merged)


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
        return self._expand(np.array([e]), relation)

    def neighborhood(self, term: str, hops: int = 1, relation: str | None = None) -> list[str]:
        """Labels within ``hops`` of an entity (either direction), the entity first, then by distance."""
        r = self.relation_id(relation) if relation is not None else None
        start = self.entity_id(term)
        seen = np.zeros(self.num_entities, dtype=bool)
        seen[start] = True
        order = [np.array([start])]
        frontier = order[0]
        for _ in range(hops):
            if frontier.size == 0:
                break
            reached = np.unique(self._expand(frontier, r))
            frontier = reached[~seen[reached]]
            seen[frontier] = True
            order.append(frontier)
        return [self.entities[e] for e in np.concatenate(order).tolist()]

    def _expand(self, frontier: NDArray[np.integer], relation: int | None) -> NDArray[np.int32]:
        """Every entity adjacent (either direction) to some entity of ``frontier``, with repeats."""
        out_edges = _ranges(self.out_indptr[frontier], self.out_indptr[frontier + 1])
        in_edges = self.in_by_rel[_ranges(self.in_indptr[frontier], self.in_indptr[frontier + 1])]
        if relation is not None:
            out_edges = out_edges[self.rel[out_edges] == relation]
            in_edges = in_edges[self.rel[in_edges] == relation]
        return np.concatenate([self.tail[out_edges], self.head[in_edges]])

    def relation_path(self, source: str, target: str, relations: Sequence[str] | None = None) -> FactList:
        """The strongest chain of facts between two concepts (either direction).

        Edge cost is ``1 / weight`` (Dijkstra), so heavier facts make shorter paths.

        Raises:
            NoPathError: If the concepts are not connected (through the allowed relations).
        """
        allowed = {self.relation_id(r) for r in relations} if relations else None
        s, t = self.entity_id(source), self.entity_id(target)
        best = {s: 0.0}
        back: dict[int, int] = {}
        heap = [(0.0, s)]
        while heap:
            cost, u = heapq.heappop(heap)
            if u == t:
                break
            if cost > best[u]:
                continue
            for e in self._incident(u):
                if allowed is not None and int(self.rel[e]) not in allowed:
                    continue
                v = int(self.tail[e]) if int(self.head[e]) == u else int(self.head[e])
                c = cost + 1.0 / max(float(self.weight[e]), 1e-9)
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
            node = int(self.head[e]) if int(self.tail[e]) == node else int(self.tail[e])
        return self.facts_of(edges[::-1])

    def _incident(self, u: int) -> Iterator[int]:
        yield from range(int(self.out_indptr[u]), int(self.out_indptr[u + 1]))
        yield from self.in_by_rel[int(self.in_indptr[u]) : int(self.in_indptr[u + 1])].tolist()

    def subgraph(self, concepts: Iterable[str], relations: Sequence[str] | None = None) -> KnowledgeGraph:
        """The graph induced by a set of concepts (and relations): AKCR-AH's per-step sampling."""
        ids = np.array(sorted({self.entity_id(c) for c in concepts}), dtype=np.int64)
        member = np.zeros(self.num_entities, dtype=bool)
        member[ids] = True
        keep = member[self.head] & member[self.tail]
        if relations:
            keep &= np.isin(self.rel, [self.relation_id(r) for r in relations])
        local = np.full(self.num_entities, -1, dtype=np.int64)
        local[ids] = np.arange(ids.size)
        attrs = {k: v[ids] for k, v in self.attrs.items()}
        return KnowledgeGraph.from_arrays(
            [self.entities[i] for i in ids],
            self.relations,
            local[self.head[keep]],
            self.rel[keep],
            local[self.tail[keep]],
            self.weight[keep],
            attrs=attrs,
            aliases=self.aliases,
        )

    def random_walks(
        self, start: str, length: int, n: int = 1, seed: int | None = None, weighted: bool = True
    ) -> list[list[str]]:
        """``n`` random walks of up to ``length`` steps over out-edges (weight-proportional by default)."""
        rng = np.random.default_rng(seed)
        s = self.entity_id(start)
        walks = []
        for _ in range(n):
            walk = [s]
            for _ in range(length):
                lo, hi = int(self.out_indptr[walk[-1]]), int(self.out_indptr[walk[-1] + 1])
                if lo == hi:
                    break
                w = self.weight[lo:hi]
                p = w / w.sum() if weighted and w.sum() > 0 else None
                walk.append(int(self.tail[lo + rng.choice(hi - lo, p=p)]))
            walks.append([self.entities[e] for e in walk])
        return walks


def _duplicate_groups(
    key: NDArray[np.int64], weight: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Rows grouped by ``key``, heaviest first within a group, and a mask of each group's first row.

    Rows whose key is unique come first, as they are; only rows sharing a key are sorted. Keys are
    hashed (Arrow's dictionary encoding) for large inputs, so a dump without duplicates costs no sort.
    """
    if key.size >= 100_000:
        import pyarrow as pa
        import pyarrow.compute as pc

        codes = pc.dictionary_encode(pa.array(key)).indices.to_numpy(zero_copy_only=False).astype(np.int64)
    else:
        codes = np.unique(key, return_inverse=True)[1].reshape(-1)
    counts = np.bincount(codes)
    shared = counts[codes] > 1
    single = np.flatnonzero(~shared)
    dup = np.flatnonzero(shared)
    dup = dup[np.lexsort((-weight[dup], codes[dup]))]
    starts = np.ones(dup.size, dtype=bool)
    starts[1:] = codes[dup][1:] != codes[dup][:-1]
    order = np.concatenate([single, dup])
    first = np.concatenate([np.ones(single.size, dtype=bool), starts])
    return order, first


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
