"""Knowledge graphs: a fast triple store, loaders for real files, aliases, queries, priors, persistence.

Examples:
    >>> from kgnav.knowledge import default_knowledge
    >>> kg = default_knowledge()
    >>> kg.top_k("pillow", 1, relation="AtLocation")[0].tail
    'bedroom'
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

from kgnav.errors import ConfigError, DataFormatError, DataNotFound
from kgnav.knowledge.aliases import AliasMap
from kgnav.knowledge.builder import GraphBuilder
from kgnav.knowledge.loaders import Errors, LoadReport, open_text
from kgnav.knowledge.store import Fact, FactList, KnowledgeGraph

__all__ = [
    "AliasMap",
    "Fact",
    "FactList",
    "Format",
    "GraphBuilder",
    "KnowledgeGraph",
    "default_knowledge",
    "detect_format",
    "load",
]

Format = str
"""A format name registered under kind ``"format"`` (``conceptnet``, ``jsonld``, ``vg``, ``rdf``, ``csv``,
``triples``, or a plugin's), ``"store"`` for a saved store, or ``"auto"`` to detect it per file."""

RDF_SUFFIXES = (".ttl", ".nt", ".rdf", ".owl", ".xml", ".n3", ".jsonld", ".trig", ".nq")


def detect_format(path: str | Path) -> Format:
    """Guess a file's format from its name and first bytes."""
    p = Path(path)
    from kgnav.knowledge.persist import is_store

    if p.is_dir():
        if is_store(p):
            return "store"
        raise DataFormatError("a folder that is not a saved store", source=p, fix="pass a file, or a store folder")
    name = p.name.lower().removesuffix(".gz")
    if name.endswith(RDF_SUFFIXES):
        return "rdf"
    with open_text(p) as fh:
        head = fh.read(4096)
    first = head.lstrip().split("\n", 1)[0]
    if name.endswith(".json"):
        return "jsonld" if '"edges"' in head or '"@context"' in head else "vg"
    if first.startswith("/a/[") and first.count("\t") == 4:
        return "conceptnet"
    if first.startswith("<") and "> <" in first:
        return "triples"
    if name.endswith((".csv", ".tsv", ".txt")):
        return "csv"
    raise DataFormatError("cannot tell the format", source=p, fix="pass --format conceptnet|jsonld|vg|rdf|csv|triples")


def load(
    sources: str | Path | Sequence[str | Path],
    *,
    format: Format = "auto",
    lang: str | None = "en",
    errors: Errors = "skip",
    aliases: AliasMap | None = None,
    provenance: bool = True,
    progress: bool = False,
    reports: list[LoadReport] | None = None,
) -> KnowledgeGraph:
    """Load one or more knowledge files (or a saved store) into one graph.

    Args:
        sources: Files of any supported format, mixed; or one saved store folder.
        format: Force a format instead of detecting it per file.
        lang: Language filter for ConceptNet (``None``: all languages).
        errors: ``"skip"`` bad rows (counted in ``reports``) or ``"strict"`` (raise, naming file:line).
        aliases: Alias map applied while loading.
        provenance: Keep per-edge provenance.
        progress: Show progress bars.
        reports: A list that receives one :class:`LoadReport` per file.
    """
    paths = [Path(sources)] if isinstance(sources, str | Path) else [Path(s) for s in sources]
    if not paths:
        raise ConfigError("sources", [], fix="give at least one file")
    formats = [detect_format(p) if format == "auto" else format for p in paths]
    if "store" in formats:
        if len(paths) > 1:
            raise ConfigError("sources", [str(p) for p in paths], fix="open a saved store on its own")
        from kgnav.knowledge.persist import open_store

        return open_store(paths[0])
    builder = GraphBuilder(aliases=aliases or AliasMap(), provenance=provenance)
    for path, fmt in zip(paths, formats, strict=True):
        report = _load_one(path, fmt, builder, lang=lang, errors=errors, progress=progress)
        if reports is not None:
            reports.append(report)
    return builder.build()


def _load_one(
    path: Path, fmt: str, builder: GraphBuilder, *, lang: str | None, errors: Errors, progress: bool
) -> LoadReport:
    """Read one file with the reader the registry names for ``fmt`` (kind ``"format"``; plugins add more)."""
    from kgnav.registry import get

    if not path.is_file():
        raise DataNotFound(path, what="knowledge file")
    reader = get("format", fmt)
    report: LoadReport = reader(path, builder, lang=lang, errors=errors, progress=progress)
    return report


@lru_cache(maxsize=1)
def default_knowledge() -> KnowledgeGraph:
    """The shipped household knowledge base (the top-level ``knowledge/`` folder)."""
    from kgnav.paths import knowledge_root

    root = knowledge_root()
    files = sorted(root.glob("*.tsv"))
    if not files:
        raise DataNotFound(root, what="shipped knowledge (*.tsv)", fix="reinstall kgnav or set KGNAV_KNOWLEDGE")
    return load(files, format="csv")
