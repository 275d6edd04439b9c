"""``GraphBuilder``: accumulates triples (labels or ids, weights, provenance) and builds a ``KnowledgeGraph``.

Duplicate ``(head, relation, tail)`` rows are merged at :meth:`GraphBuilder.build` by one rule: the
heaviest weight is kept, and the provenance of every merged row (sources unioned).

Examples:
    >>> b = GraphBuilder()
    >>> b.add("cup", "AtLocation", "kitchen", 2.0)
    >>> b.add("cup", "AtLocation", "kitchen", 3.0)
    >>> b.build().merged
    1
"""

from __future__ import annotations

import itertools
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.knowledge.aliases import AliasMap

from .provenance import ArrowStrings, Provenance, take_strings
from .store import KnowledgeGraph

__all__ = ["GraphBuilder"]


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
            texts = take_strings(everything, members_rows)[:]
            for _, members in itertools.groupby(
                zip(group[multi].tolist(), members_rows.tolist(), texts, strict=True), key=lambda x: x[0]
            ):
                rows = list(members)
                merged[rows[0][1]] = "\n".join(dict.fromkeys(t for _, _, t in rows if t))
        return Provenance(list(self._datasets), dataset, everything, source_row[keep].copy(), merged)


def _duplicate_groups(
    key: NDArray[np.integer], weight: NDArray[np.float64]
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
