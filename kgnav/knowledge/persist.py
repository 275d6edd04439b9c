"""Saving a :class:`KnowledgeGraph` to a directory and reopening it memory-mapped.

Layout: ``<dir>/CURRENT`` names a version folder ``<dir>/v-<n>/`` that holds the arrays as ``.npy``
files (opened with ``mmap_mode="r"``), the vocabularies as newline-separated text, and the aliases,
attributes and provenance. A save writes a complete new version folder, flushes it to disk, then
atomically replaces ``CURRENT`` (``os.replace``) and only then removes the old version: a writer
killed at any point leaves the previous store readable.

Examples:
    >>> import tempfile
    >>> from kgnav.knowledge.builder import GraphBuilder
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

import numpy as np

from kgnav.errors import ConfigError, DataFormatError, DataNotFound
from kgnav.knowledge.aliases import AliasMap
from kgnav.knowledge.provenance import ArrowStrings, Provenance
from kgnav.knowledge.store import KnowledgeGraph

__all__ = ["FORMAT_VERSION", "check_store_folder", "is_store", "open_store", "save"]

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


def check_store_folder(path: str | Path) -> Path:
    """``path`` as a folder a store may be written to (new, or a folder); nothing is created.

    Raises:
        ConfigError: If ``path`` is a file (it is left as it is).
    """
    root = Path(path)
    if root.exists() and not root.is_dir():
        raise ConfigError("out", str(root), fix="a folder for the store (this is a file; nothing was written)")
    return root


def save(kg: KnowledgeGraph, path: str | Path) -> Path:
    """Write ``kg`` to the directory ``path`` atomically; returns the version folder written."""
    root = check_store_folder(path)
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
        prov = kg.provenance
        for name, array in (("dataset", prov.dataset), ("prov_rows", prov.rows)):
            with (version / f"{name}.npy").open("wb") as fh:
                np.save(fh, array)
        _write_text(version / "datasets.txt", "\n".join(prov.datasets))
        _write_text(version / "merged.json", json.dumps({str(k): v for k, v in prov.merged.items()}))
        _write_info(version / "info.arrow", prov.info)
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
        provenance = Provenance(
            _read_lines(version / "datasets.txt"),
            np.load(version / "dataset.npy", mmap_mode="r"),
            _read_info(version / "info.arrow"),
            np.load(version / "prov_rows.npy", mmap_mode="r"),
            {int(k): v for k, v in json.loads((version / "merged.json").read_text()).items()},
        )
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


def _write_info(path: Path, info: Sequence[str]) -> None:
    """Source records as one Arrow IPC file (reopened memory-mapped, read only when asked for)."""
    import pyarrow as pa

    array = info.array if isinstance(info, ArrowStrings) else pa.array(list(info), type=pa.string())
    table = pa.table({"info": array})
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, table.schema) as writer:
        writer.write_table(table)


def _read_info(path: Path) -> Sequence[str]:
    import pyarrow as pa

    return ArrowStrings(pa.ipc.open_file(pa.memory_map(str(path))).read_all().column("info"))


def _read_lines(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    return text.split("\n") if text else []
