"""Where an object label may be placed in a house: room weights for a task vocabulary, with each label's source.

A house generator places a label only where some knowledge says which rooms hold it. ASKNAV's 289 labels
are Matterport3D raw categories ("toilet paper holder", "easy chair", "books"); the shipped household
knowledge names about a third of them. :func:`place_labels` finds room weights for the rest, trying in
order, and records which source gave each label:

1. ``shipped``: the given knowledge graph's location facts (``AtLocation`` ... to a room type);
2. ``conceptnet``: a ConceptNet ``AtLocation`` dump (``aloof_conceptnet56_household``): facts to a room type
   directly, and facts to a thing that step 1 places (``books AtLocation shelf``, shelf → rooms), whose
   weight spreads over that thing's rooms in proportion;
3. ``mp3d:<category>``: the Matterport3D category mapping (``category_mapping.tsv``): a raw label inherits
   the rooms of its ``category``, ``mpcat40`` or ``nyu40class`` name when steps 1-2 place that name
   (``easy chair`` → ``chair``); the catch-all classes (misc, objects, void, unlabeled) are not used.

Every form tried is the label itself and its singular ("towels" → "towel"). Labels no source places are
left out and listed, never dropped silently (:class:`Placement.left_out`).

Examples:
    >>> from kgnav.knowledge import GraphBuilder
    >>> b = GraphBuilder(); b.add("cup", "AtLocation", "kitchen", 2.0); b.add("shelf", "AtLocation", "study", 1.0)
    >>> p = place_labels(["cups", "sock"], ["kitchen", "study"], b.build())
    >>> p.sources, p.left_out, p.counts.tolist()
    ({'cups': 'shipped'}, ['sock'], [[2.0, 0.0]])
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import DataFormatError, DataNotFound

from .priors import LOCATION_RELATIONS, object_room_prior
from .store import KnowledgeGraph

__all__ = ["GENERIC_CATEGORIES", "Placement", "place_labels", "read_category_mapping", "singulars"]

GENERIC_CATEGORIES = frozenset({"misc", "objects", "void", "unlabeled", "otherfurniture", "otherprop", "other"})
"""Matterport3D / NYU catch-all classes: inheriting their rooms would say nothing about the label."""

F = NDArray[np.float64]


@dataclass
class Placement:
    """Room weights for the placeable labels of a vocabulary, with where each came from.

    Attributes:
        labels: The labels placed (rows of :attr:`counts`), in vocabulary order.
        rooms: Room types (columns).
        counts: ``(L, R)`` summed fact weights.
        sources: Label → ``"shipped"``, ``"conceptnet"`` or ``"mp3d:<category>"``.
        left_out: Labels no source places, in vocabulary order.
    """

    labels: list[str]
    rooms: list[str]
    counts: F
    sources: dict[str, str]
    left_out: list[str]

    def report(self) -> str:
        """A text report: counts per source, then each label with its source, then the labels left out."""
        total = len(self.labels) + len(self.left_out)
        kinds: dict[str, int] = {}
        for source in self.sources.values():
            key = source.split(":")[0]
            kinds[key] = kinds.get(key, 0) + 1
        lines = [f"{len(self.labels)} of {total} labels placeable; " + ", ".join(f"{k} {n}" for k, n in kinds.items())]
        lines += [f"  {label}\t{self.sources[label]}" for label in self.labels]
        lines.append(f"left out ({len(self.left_out)}): " + ", ".join(self.left_out))
        return "\n".join(lines)


def singulars(label: str) -> list[str]:
    """The label and the singular forms worth trying ("shelves" → "shelve", "shelf"; "boxes" → "box")."""
    forms = [label]
    if label.endswith("ves"):
        forms += [label[:-1], label[:-3] + "f"]
    elif label.endswith("ies"):
        forms.append(label[:-3] + "y")
    elif label.endswith(("ses", "xes", "ches", "shes")):
        forms.append(label[:-2])
    elif label.endswith("s") and not label.endswith("ss"):
        forms.append(label[:-1])
    return forms


def read_category_mapping(path: str | Path) -> dict[str, list[str]]:
    """Matterport3D ``category_mapping.tsv``: raw category → its ``category``, ``mpcat40``, ``nyu40class`` names.

    Raises:
        DataNotFound: The file does not exist.
        DataFormatError: A required column is missing (naming the file and line 1).
    """
    path = Path(path)
    if not path.is_file():
        raise DataNotFound(
            path,
            what="Matterport3D category mapping",
            fix="point at category_mapping.tsv (shared: knowledge/matterport3d_metadata)",
        )
    out: dict[str, list[str]] = {}
    with path.open(encoding="utf-8", newline="") as fh:
        rows = csv.DictReader(fh, delimiter="\t")
        needed = {"raw_category", "category", "mpcat40", "nyu40class"}
        if rows.fieldnames is None or not needed <= set(rows.fieldnames):
            raise DataFormatError(
                f"columns {rows.fieldnames}",
                source=str(path),
                line=1,
                fix=f"a category mapping has the columns {sorted(needed)}",
            )
        for row in rows:
            names = [row["category"], row["mpcat40"], row["nyu40class"]]
            out[row["raw_category"].strip()] = [n.strip() for n in names if n and n.strip()]
    return out


def _room_rows(kg: KnowledgeGraph, rooms: Sequence[str]) -> dict[str, F]:
    prior = object_room_prior(kg, rooms=rooms, alpha=0.0)
    return {o: prior.counts[i] for i, o in enumerate(prior.objects) if prior.counts[i].sum() > 0}


def _conceptnet_row(
    kg: KnowledgeGraph, forms: Iterable[str], room_index: Mapping[str, int], places: Mapping[str, F], size: int
) -> F:
    row = np.zeros(size)
    relations = [r for r in LOCATION_RELATIONS if r in kg.relation_index]
    for form in forms:
        if kg.aliases.canonical(form) not in kg.entity_index:
            continue
        for relation in relations:
            for fact in kg.facts(form, relation):
                if fact.tail in room_index:
                    row[room_index[fact.tail]] += fact.weight
                elif fact.tail in places:  # a receptacle placed in rooms: spread the weight over them
                    holder = places[fact.tail]
                    row += fact.weight * holder / holder.sum()
    return row


def place_labels(
    labels: Sequence[str],
    rooms: Sequence[str],
    kg: KnowledgeGraph,
    conceptnet: KnowledgeGraph | None = None,
    categories: Mapping[str, Sequence[str]] | None = None,
) -> Placement:
    """Room weights for ``labels`` from ``kg``, then ``conceptnet``, then the Matterport3D ``categories``.

    Args:
        labels: The vocabulary to place (ASKNAV's 289 labels).
        rooms: Room types of the houses.
        kg: The knowledge the houses are drawn from (the shipped household knowledge).
        conceptnet: A ConceptNet ``AtLocation`` graph (``None``: skip step 2).
        categories: Raw category → category names, from :func:`read_category_mapping` (``None``: skip step 3).
    """
    room_index = {r: k for k, r in enumerate(rooms)}
    shipped = _room_rows(kg, rooms)

    def direct(name: str) -> tuple[F, str] | None:
        for form in singulars(name):
            if form in shipped:
                return shipped[form], "shipped"
        if conceptnet is not None:
            row = _conceptnet_row(conceptnet, singulars(name), room_index, shipped, len(rooms))
            if row.sum() > 0:
                return row, "conceptnet"
        return None

    placed: list[str] = []
    counts: list[F] = []
    sources: dict[str, str] = {}
    left_out: list[str] = []
    for label in labels:
        found = direct(label)
        if found is None and categories is not None:
            for name in categories.get(label, ()):
                if name in GENERIC_CATEGORIES or name == label:
                    continue
                inherited = direct(name)
                if inherited is not None:
                    found = inherited[0], f"mp3d:{name}"
                    break
        if found is None:
            left_out.append(label)
            continue
        placed.append(label)
        counts.append(found[0])
        sources[label] = found[1]
    matrix = np.array(counts, dtype=np.float64).reshape(len(placed), len(rooms))
    return Placement(placed, list(rooms), matrix, sources, left_out)
