"""HSPNav's knowledge files: Visual Genome relation counts and category embeddings, read through our categories.

The shared ``hspnav_vg_relations`` folder (HSPNav's public knowledge, real data) holds
``matterport3D_rels.json`` (``{subject: {object: {predicate: count}}}`` between Matterport3D-style
categories) and ``object_encoding.json`` (a 300-d embedding per category). kgnav's houses name ~180
object classes; the shipped ``knowledge/hspnav_categories.csv`` puts each in one of the 39
:data:`HSPNAV_CATEGORIES`, and the two files disagree on two names (:data:`RELATION_ALIASES`:
"appliance" / "appliances", "monitor" / "tv_monitor").

:class:`CategoryEmbedding` gives a class (or category) its category's 300-d vector, and a name neither
file knows a deterministic hashed unit vector (counted in ``hashed``) — so that a graph over any
vocabulary has features.
"""

from __future__ import annotations

import csv
import hashlib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import DataFormatError, DataNotFound
from kgnav.paths import data_root, knowledge_root

__all__ = [
    "EMBEDDING_DIM",
    "HSPNAV_CATEGORIES",
    "RELATION_ALIASES",
    "CategoryEmbedding",
    "hashed_embedding",
    "hspnav_files",
    "read_categories",
    "read_object_encoding",
    "read_relations",
]

EMBEDDING_DIM = 300
"""HSPNav Sec. III-C: ω_c ∈ R^300."""
HSPNAV_CATEGORIES = (
    "appliance",
    "bathtub",
    "beam",
    "bed",
    "blinds",
    "board",
    "cabinet",
    "ceiling",
    "chair",
    "clothes",
    "column",
    "counter",
    "curtain",
    "cushion",
    "door",
    "drawer",
    "fireplace",
    "floor",
    "furniture",
    "gym equipment",
    "lighting",
    "mirror",
    "monitor",
    "objects",
    "picture",
    "plant",
    "railing",
    "seating",
    "shelving",
    "shower",
    "sink",
    "sofa",
    "stairs",
    "stool",
    "table",
    "toilet",
    "towel",
    "wall",
    "window",
)
"""The categories of HSPNav's ``object_encoding.json``."""
RELATION_ALIASES = {"appliance": "appliances", "monitor": "tv_monitor"}
"""Category → the name ``matterport3D_rels.json`` uses for it."""

Relations = dict[str, dict[str, dict[str, float]]]


def hspnav_files(root: str | Path | None = None) -> Path:
    """The shared folder of HSPNav's knowledge files (``<data>/knowledge/hspnav_vg_relations``)."""
    folder = Path(root) if root else data_root() / "knowledge" / "hspnav_vg_relations"
    if not folder.is_dir():
        raise DataNotFound(
            folder,
            what="HSPNav's knowledge files",
            fix="set KGNAV_DATA to the shared data folder (knowledge/hspnav_vg_relations)",
        )
    return folder


def _json(path: Path) -> object:
    if not path.is_file():
        raise DataNotFound(path, what=path.name, fix="the shared hspnav_vg_relations folder holds it")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise DataFormatError(
            f"invalid JSON ({err.msg})", source=str(path), line=err.lineno, fix="the file as HSPNav publishes it"
        ) from None


@lru_cache(maxsize=2)
def read_relations(root: str | None = None) -> Relations:
    """``{subject: {object: {predicate: count}}}`` from ``matterport3D_rels.json``."""
    path = hspnav_files(root) / "matterport3D_rels.json"
    raw = _json(path)
    if not isinstance(raw, dict):
        raise DataFormatError("top level is not an object", source=str(path), fix="{subject: {object: {...}}}")
    out: Relations = {}
    for subject, objects in raw.items():
        if not isinstance(objects, dict):
            raise DataFormatError(f"subject {subject!r}", source=str(path), fix="{object: {predicate: count}}")
        out[subject] = {}
        for obj, predicates in objects.items():
            try:
                out[subject][obj] = {str(p): float(c) for p, c in dict(predicates).items()}
            except (TypeError, ValueError):
                raise DataFormatError(
                    f"counts of {subject!r} -> {obj!r}", source=str(path), fix="numeric predicate counts"
                ) from None
    return out


@lru_cache(maxsize=2)
def read_object_encoding(root: str | None = None) -> dict[str, NDArray[np.float32]]:
    """``{category: 300-d vector}`` from ``object_encoding.json``."""
    path = hspnav_files(root) / "object_encoding.json"
    raw = _json(path)
    if not isinstance(raw, dict):
        raise DataFormatError("top level is not an object", source=str(path), fix="{category: [300 floats]}")
    out = {}
    for name, vec in raw.items():
        a = np.asarray(vec, dtype=np.float32)
        if a.shape != (EMBEDDING_DIM,) or not np.isfinite(a).all():
            raise DataFormatError(
                f"vector of {name!r} with shape {a.shape}",
                source=str(path),
                fix=f"{EMBEDDING_DIM} finite floats per category",
            )
        out[name] = a
    return out


@lru_cache(maxsize=2)
def read_categories(path: str | None = None) -> dict[str, str]:
    """``class → HSPNav category`` from the shipped ``hspnav_categories.csv`` (or ``path``)."""
    file = Path(path) if path else knowledge_root() / "hspnav_categories.csv"
    if not file.is_file():
        raise DataNotFound(file, what="class-to-category table", fix="reinstall kgnav or point at the csv")
    out: dict[str, str] = {}
    with file.open(encoding="utf-8", newline="") as fh:
        for number, row in enumerate(csv.DictReader(fh), 2):
            category = (row.get("category") or "").strip()
            if category not in HSPNAV_CATEGORIES:
                raise DataFormatError(
                    f"category {category!r}",
                    source=str(file),
                    line=number,
                    fix=f"one of {', '.join(HSPNAV_CATEGORIES)}",
                )
            out[(row.get("class") or "").strip()] = category
    return out


def hashed_embedding(name: str, dim: int = EMBEDDING_DIM) -> NDArray[np.float32]:
    """A deterministic unit vector for ``name`` (seeded by its BLAKE2 hash)."""
    seed = int.from_bytes(hashlib.blake2b(name.encode("utf-8"), digest_size=8).digest(), "little")
    v = np.random.default_rng(seed).standard_normal(dim)
    out: NDArray[np.float32] = (v / np.linalg.norm(v)).astype(np.float32)
    return out


class CategoryEmbedding:
    """Class or category name → HSPNav's 300-d embedding of its category (hashed where none is known).

    Args:
        encoding: ``{category: vector}`` (:func:`read_object_encoding`); ``None``: every name is hashed.
        categories: ``class → category`` (:func:`read_categories` by default).
    """

    def __init__(
        self, encoding: dict[str, NDArray[np.float32]] | None = None, categories: dict[str, str] | None = None
    ) -> None:
        self.encoding = encoding or {}
        self.categories = read_categories() if categories is None else categories
        self.hashed: set[str] = set()

    def category(self, name: str) -> str:
        """The HSPNav category of a class (itself if it is one)."""
        return name if name in HSPNAV_CATEGORIES else self.categories.get(name, name)

    def __call__(self, name: str) -> NDArray[np.float32]:
        """The embedding of ``name``'s category."""
        category = self.category(name)
        if category in self.encoding:
            return self.encoding[category]
        self.hashed.add(name)
        return hashed_embedding(category)

    def relation_name(self, name: str) -> str:
        """The name ``matterport3D_rels.json`` uses for ``name``'s category."""
        category = self.category(name)
        return RELATION_ALIASES.get(category, category)
