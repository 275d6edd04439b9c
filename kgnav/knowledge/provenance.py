"""Per-edge provenance: which file row each edge came from, its dataset, and the records merged into it.

Records stay in Arrow string buffers (:class:`ArrowStrings`) when a fast loader produced them, never as
millions of Python strings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

__all__ = ["ArrowStrings", "Provenance", "take_strings"]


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


def take_strings(info: Sequence[str], order: NDArray[np.integer]) -> Sequence[str]:
    """The records at ``order``, staying in Arrow buffers where they are."""
    if isinstance(info, ArrowStrings):
        import pyarrow as pa

        return ArrowStrings(info.array.take(pa.array(np.asarray(order, dtype=np.int64))))
    return [info[int(i)] for i in order]
