"""Alias maps: one canonical label per concept and per relation, applied at load and at query.

HSPNav harmonises Visual Genome's labels this way ("table" and "dining table"; "inside of" -> "in").
The map is reversible: every original surface form it rewrote is remembered per canonical label.

Examples:
    >>> aliases = AliasMap({"dining table": "table"}, relations={"inside of": "in"})
    >>> aliases.canonical("Dining_Table"), aliases.canonical_relation("inside of")
    ('table', 'in')
    >>> sorted(aliases.originals("table"))
    ['dining table']
"""

from __future__ import annotations

from collections.abc import Mapping

from kgnav.knowledge.labels import normalize

__all__ = ["AliasMap"]


class AliasMap:
    """Maps alias labels to canonical labels (entities and relations separately).

    Args:
        entities: ``alias -> canonical`` for concept labels (normalised: lower case, spaces).
        relations: ``alias -> canonical`` for relation names (matched case-insensitively).
    """

    def __init__(self, entities: Mapping[str, str] | None = None, relations: Mapping[str, str] | None = None) -> None:
        self.entities: dict[str, str] = {}
        self.relations: dict[str, str] = {}
        self._seen: dict[str, set[str]] = {}
        for alias, canonical in (entities or {}).items():
            self.add(alias, canonical)
        for alias, canonical in (relations or {}).items():
            self.add_relation(alias, canonical)

    def __len__(self) -> int:
        return len(self.entities) + len(self.relations)

    def add(self, alias: str, canonical: str) -> None:
        """Make ``alias`` an alias of ``canonical`` (a canonical label never becomes an alias itself)."""
        a, c = normalize(alias), normalize(canonical)
        if a != c:
            self.entities[a] = self.entities.get(c, c)

    def add_relation(self, alias: str, canonical: str) -> None:
        """Make relation ``alias`` an alias of ``canonical``."""
        a, c = " ".join(alias.lower().split()), " ".join(canonical.split())
        if a != c.lower():
            self.relations[a] = c

    def canonical(self, label: str) -> str:
        """The canonical form of a concept label (normalised, alias resolved)."""
        norm = label if label in self.entities else normalize(label)
        found = self.entities.get(norm)
        if found is None:
            return norm
        self._seen.setdefault(found, set()).add(norm)
        return found

    def canonical_relation(self, name: str) -> str:
        """The canonical relation name (alias resolved; unknown names kept as given)."""
        return self.relations.get(" ".join(name.lower().split()), name)

    def originals(self, canonical: str) -> set[str]:
        """Surface forms that were rewritten to ``canonical`` so far (the map's reverse)."""
        return set(self._seen.get(canonical, set())) | {a for a, c in self.entities.items() if c == canonical}

    def to_dict(self) -> dict[str, dict[str, str]]:
        """A JSON-ready form (for persistence)."""
        return {"entities": dict(self.entities), "relations": dict(self.relations)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Mapping[str, str]]) -> AliasMap:
        """Inverse of :meth:`to_dict`."""
        out = cls()
        out.entities = dict(data.get("entities", {}))
        out.relations = dict(data.get("relations", {}))
        return out
