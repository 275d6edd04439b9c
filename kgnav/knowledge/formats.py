"""File readers by format name: what :func:`kgnav.knowledge.load` dispatches through the registry.

Each reader has one signature, ``reader(path, builder, *, lang, errors, progress) -> LoadReport``, and is
registered under kind ``"format"`` (``kgnav kg load --format NAME``); a plugin adds a format by
registering a reader of the same shape.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from kgnav.errors import DataFormatError
from kgnav.knowledge.builder import GraphBuilder
from kgnav.knowledge.loaders import (
    Errors,
    LoadReport,
    iter_lines,
    open_text,
    read_conceptnet,
    read_conceptnet_jsonld,
    read_table,
    read_triple_lines,
    read_vg_relations,
)

__all__ = ["ARROW_MIN_BYTES", "conceptnet", "csv", "jsonld", "rdf", "triples", "vg"]

ARROW_MIN_BYTES = 8 << 20
"""ConceptNet dumps from this size up are read by the vectorised Arrow reader (smaller ones row by row,
which is as fast for them and spares the Arrow import)."""


def _is_gzip(path: Path) -> bool:
    with path.open("rb") as fh:
        return fh.read(2) == b"\\x1f\\x8b"


def _json(path: Path) -> Any:
    try:
        with open_text(path) as fh:
            return json.load(fh)
    except json.JSONDecodeError as err:
        raise DataFormatError(f"not valid JSON ({err.msg})", source=path, line=err.lineno) from None


def conceptnet(path: Path, builder: GraphBuilder, *, lang: str | None, errors: Errors, progress: bool) -> LoadReport:
    """A ConceptNet 5 assertion dump (``.csv`` / ``.csv.gz``); large plain files take the Arrow fast path."""
    from kgnav.knowledge.conceptnet_fast import read_conceptnet_file

    if not _is_gzip(path) and path.stat().st_size >= ARROW_MIN_BYTES:
        fast = read_conceptnet_file(path, builder, lang=lang, errors=errors, progress=progress)
        if fast is not None:
            return fast
    with open_text(path) as fh:
        return read_conceptnet(fh, builder, source=str(path), lang=lang, errors=errors, progress=progress)


def jsonld(path: Path, builder: GraphBuilder, *, lang: str | None, errors: Errors, progress: bool) -> LoadReport:
    """A ConceptNet JSON-LD API response (an ``edges`` list)."""
    return read_conceptnet_jsonld(_json(path), builder, source=str(path), lang=lang, errors=errors)


def vg(path: Path, builder: GraphBuilder, *, lang: str | None, errors: Errors, progress: bool) -> LoadReport:
    """Visual Genome relation counts ``{subject: {object: {predicate: count}}}``."""
    return read_vg_relations(_json(path), builder, source=str(path), errors=errors)


def triples(path: Path, builder: GraphBuilder, *, lang: str | None, errors: Errors, progress: bool) -> LoadReport:
    """``<subject> <predicate> <object>`` lines."""
    return read_triple_lines(iter_lines(path), builder, source=str(path), errors=errors)


def csv(path: Path, builder: GraphBuilder, *, lang: str | None, errors: Errors, progress: bool) -> LoadReport:
    """A CSV / TSV table of (head, relation, tail[, weight])."""
    return read_table(path, builder, errors=errors)


def rdf(path: Path, builder: GraphBuilder, *, lang: str | None, errors: Errors, progress: bool) -> LoadReport:
    """An RDF file through rdflib (Turtle, N-Triples, RDF/XML, JSON-LD, ...)."""
    from kgnav.knowledge.rdf import read_rdf

    return read_rdf(path, builder)
