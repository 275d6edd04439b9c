"""Labels for knowledge-graph nodes and relations.

ConceptNet node URIs look like ``/c/<lang>/<term>[/<pos>[/<sense>...]]``; kgnav's label is the term in
lower case with underscores as spaces, and the language, part of speech and sense stay as attributes.
Relations are named by their short name (``/r/AtLocation`` -> ``"AtLocation"``). Anything else (an
``http://`` URL, a plain word) keeps its text, lower-cased only when it is a plain word.

Examples:
    >>> parse_node("/c/en/dining_table/n/wn/artifact")
    NodeLabel(label='dining table', lang='en', pos='n', sense='wn/artifact')
    >>> relation_name("/r/AtLocation"), relation_name("locatedAt")
    ('AtLocation', 'locatedAt')
    >>> normalize("Dining_Table ")
    'dining table'
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["NodeLabel", "normalize", "parse_node", "relation_name"]


class NodeLabel(NamedTuple):
    """A node's label and the attributes its URI carried."""

    label: str
    lang: str
    pos: str
    sense: str


def normalize(text: str) -> str:
    """The canonical form of a plain label: lower case, underscores and runs of spaces as one space."""
    return " ".join(text.replace("_", " ").replace("#", " ").lower().split())


def parse_node(uri: str) -> NodeLabel:
    """Split a ConceptNet node URI into label, language, part of speech and sense."""
    if uri.startswith("/c/"):
        parts = uri.split("/")  # ['', 'c', lang, term, pos?, sense...]
        if len(parts) >= 4:
            return NodeLabel(normalize(parts[3]), parts[2], parts[4] if len(parts) > 4 else "", "/".join(parts[5:]))
    if "://" in uri:
        return NodeLabel(uri, "", "", "")
    return NodeLabel(normalize(uri), "", "", "")


def relation_name(uri: str) -> str:
    """The short name of a relation URI (``/r/IsA`` -> ``IsA``); other names are kept as given."""
    if uri.startswith("/r/"):
        return uri[3:].rstrip("/")
    return uri.strip()
