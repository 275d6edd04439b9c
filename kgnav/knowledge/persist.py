"""Saving a :class:`KnowledgeGraph` to a directory and reopening it memory-mapped.

Layout: ``<dir>/CURRENT`` names a version folder ``<dir>/v-<n>/`` that holds the arrays as ``.npy``
files (opened with ``mmap_mode="r"``), the vocabularies as newline-separated text, and the aliases,
attributes and provenance. A save writes a complete new version folder, flushes it to disk, then
atomically replaces ``CURRENT`` (``os.replace``) and only then removes the old version: a writer
killed at any point leaves the previous store readable.

Examples:
    >>> import tempfile
    >>> from kgnav.knowledge.store import GraphBuilder
    >>> b = GraphBuilder(); b.add("cup", "AtLocation", "kitchen", 2.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     version = save(b.build(), tmp + "/kg")
    ...     open_store(tmp + "/kg").facts("cup")[0].tail
    'kitchen'
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import overload

import numpy as np

from kgnav.errors import DataFormatError, DataNotFound
from kgnav.knowledge.aliases import AliasMap
from kgnav.knowledge.store import KnowledgeGraph, Provenance

__all__ = ["FORMAT_VERSION", "is_store", "open_store", "save"]

FORMAT_VERSION = 1
ARRAYS = ("head", "rel", "tail", "weight", "out_indptr", "in_indptr", "out_by_weight", "in_by_rel", "in_by_weight")


def is_store(path: str | Path) -> bool:
    """Whether ``path`` is a saved store."""
    return (Path(path) / "CURRENT").is_file()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_text(path: Path, text: str) -> None:
    with path.open("w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def save(kg: KnowledgeGraph, path: str | Path) -> Path:
    """Write ``kg`` to the directory ``path`` atomically; returns the version folder written."""
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    n = 1 + max([int(p.name[2:]) for p in root.glob("v-*") if p.name[2:].isdigit()], default=0)
    version = root / f"v-{n}"
    version.mkdir()
    for name in ARRAYS:
        with (version / f"{name}.npy").open("wb") as fh:
            np.save(fh, np.ascontiguousarray(getattr(kg, name)))
            fh.flush()
            os.fsync(fh.fileno())
    _write_text(version / "entities.txt", "\n".join(kg.entities))
    _write_text(version / "relations.txt", "\n".join(kg.relations))
    meta = {
        "format": FORMAT_VERSION,
        "merged": kg.merged,
        "aliases": kg.aliases.to_dict(),
        "attrs": sorted(kg.attrs),
        "provenance": kg.provenance is not None,
    }
    _write_text(version / "meta.json", json.dumps(meta))
    for name, values in kg.attrs.items():
        _write_text(version / f"attr-{name}.txt", "\n".join(str(x) for x in values))
    if kg.provenance is not None:
        with (version / "dataset.npy").open("wb") as fh:
            np.save(fh, kg.provenance.dataset)
        _write_text(version / "datasets.txt", "\n".join(kg.provenance.datasets))
        _write_text(version / "info.jsonl", "\n".join(json.dumps(x) for x in kg.provenance.info))
    _fsync_dir(version)
    tmp = root / "CURRENT.tmp"
    _write_text(tmp, version.name)
    os.replace(tmp, root / "CURRENT")
    _fsync_dir(root)
    for stale in root.glob("v-*"):  # the old version, and any left by a writer that was killed
        if stale.name != version.name:
            shutil.rmtree(stale, ignore_errors=True)
    return version


def open_store(path: str | Path) -> KnowledgeGraph:
    """Reopen a saved store; arrays are memory-mapped, nothing is parsed until needed.

    Raises:
        DataNotFound: If ``path`` is not a saved store.
        DataFormatError: If it was written by an unknown format version.
    """
    root = Path(path)
    if not is_store(root):
        raise DataNotFound(root, what="knowledge store (a folder with CURRENT)", fix="create one with `kgnav kg load`")
    version = root / (root / "CURRENT").read_text().strip()
    meta = json.loads((version / "meta.json").read_text())
    if meta.get("format") != FORMAT_VERSION:
        raise DataFormatError(f"store format {meta.get('format')!r}", source=version / "meta.json", fix="re-create it")
    arrays = {name: np.load(version / f"{name}.npy", mmap_mode="r") for name in ARRAYS}
    entities = _read_lines(version / "entities.txt")
    relations = _read_lines(version / "relations.txt")
    provenance = None
    if meta.get("provenance"):
        info = LazyJsonLines(version / "info.jsonl")
        provenance = Provenance(_read_lines(version / "datasets.txt"), np.load(version / "dataset.npy"), info)
    attrs = {k: np.array(_read_lines(version / f"attr-{k}.txt"), dtype=object) for k in meta.get("attrs", [])}
    return KnowledgeGraph(
        entities,
        relations,
        arrays,
        attrs=attrs,
        provenance=provenance,
        aliases=AliasMap.from_dict(meta.get("aliases", {})),
        merged=int(meta.get("merged", 0)),
    )


class LazyJsonLines(Sequence[str]):
    """A file of JSON strings, one a line, read on first access and decoded item by item."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._lines: list[str] | None = None

    def _all(self) -> list[str]:
        if self._lines is None:
            self._lines = _read_lines(self.path)
        return self._lines

    def __len__(self) -> int:
        return len(self._all())

    @overload
    def __getitem__(self, i: int) -> str: ...
    @overload
    def __getitem__(self, i: slice) -> list[str]: ...
    def __getitem__(self, i: int | slice) -> str | list[str]:
        lines = self._all()
        if isinstance(i, slice):
            return [json.loads(x) for x in lines[i]]
        return str(json.loads(lines[i]))


def _read_lines(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    return text.split("\n") if text else []
