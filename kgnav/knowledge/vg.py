"""Visual Genome vocabularies: the VG-150 scene-graph dictionaries (label <-> index maps and counts).

``VG-SGG-dicts-with-attri.json`` (Xu et al. 2017's split, as scene-graph benchmarks ship it) holds no
triples; it fixes the label vocabulary and index order of objects, predicates and attributes, with
instance counts. Index 0 is the implicit background class.

Examples:
    >>> vocab = parse_sgg_dicts({"label_to_idx": {"cup": 2, "table": 1}, "predicate_to_idx": {"on": 1},
    ...                          "object_count": {"cup": 5, "table": 9}, "predicate_count": {"on": 4}})
    >>> vocab.objects, vocab.object_index("cup"), vocab.object_count["table"]
    (['__background__', 'table', 'cup'], 2, 9)
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kgnav.errors import DataFormatError, NodeNotFound
from kgnav.knowledge.aliases import AliasMap
from kgnav.knowledge.loaders import open_text

__all__ = ["SggVocabulary", "load_sgg_dicts", "parse_sgg_dicts"]

BACKGROUND = "__background__"


@dataclass
class SggVocabulary:
    """Objects, predicates and attributes in index order (index 0: background), with counts."""

    objects: list[str]
    predicates: list[str]
    attributes: list[str]
    object_count: dict[str, int] = field(default_factory=dict)
    predicate_count: dict[str, int] = field(default_factory=dict)
    attribute_count: dict[str, int] = field(default_factory=dict)

    def object_index(self, label: str, aliases: AliasMap | None = None) -> int:
        """Index of an object class (after aliasing)."""
        name = aliases.canonical(label) if aliases else label
        try:
            return self.objects.index(name)
        except ValueError:
            raise NodeNotFound(label, where="the VG object vocabulary", fix="use vocab.objects") from None

    def predicate_index(self, name: str) -> int:
        """Index of a predicate."""
        try:
            return self.predicates.index(name)
        except ValueError:
            raise NodeNotFound(name, where="the VG predicates", fix="use vocab.predicates") from None


def _ordered(table: object, key: str, source: str | None) -> list[str]:
    if table is None:
        return [BACKGROUND]
    if not isinstance(table, Mapping) or not all(isinstance(v, int) for v in table.values()):
        raise DataFormatError(f"field {key!r} is not a {{label: index}} object", source=source)
    size = max(table.values(), default=0) + 1
    out = [BACKGROUND] + [""] * (size - 1)
    for label, idx in table.items():
        if idx <= 0 or out[idx]:
            raise DataFormatError(f"field {key!r}: index {idx} of {label!r} is 0 or repeated", source=source)
        out[idx] = label
    if "" in out:
        raise DataFormatError(f"field {key!r}: indices are not contiguous from 1", source=source)
    return out


def parse_sgg_dicts(data: Mapping[str, Any], source: str | None = None) -> SggVocabulary:
    """Vocabularies from a parsed ``VG-SGG-dicts`` object."""
    if not isinstance(data, Mapping) or "label_to_idx" not in data:
        raise DataFormatError("no 'label_to_idx': not a VG-SGG dictionary file", source=source)
    return SggVocabulary(
        objects=_ordered(data["label_to_idx"], "label_to_idx", source),
        predicates=_ordered(data.get("predicate_to_idx"), "predicate_to_idx", source),
        attributes=_ordered(data.get("attribute_to_idx"), "attribute_to_idx", source),
        object_count={str(k): int(v) for k, v in data.get("object_count", {}).items()},
        predicate_count={str(k): int(v) for k, v in data.get("predicate_count", {}).items()},
        attribute_count={str(k): int(v) for k, v in data.get("attribute_count", {}).items()},
    )


def load_sgg_dicts(path: str | Path) -> SggVocabulary:
    """Load ``VG-SGG-dicts-with-attri.json``."""
    try:
        with open_text(path) as fh:
            data = json.load(fh)
    except json.JSONDecodeError as err:
        raise DataFormatError(f"not valid JSON ({err.msg})", source=path, line=err.lineno) from None
    return parse_sgg_dicts(data, source=str(path))
