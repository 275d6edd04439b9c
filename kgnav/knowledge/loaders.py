r"""Streaming loaders for real knowledge files, all feeding one :class:`GraphBuilder`.

Formats: ConceptNet 5 assertion dumps (``.csv`` / ``.csv.gz``, five tab-separated columns), ConceptNet
JSON-LD API responses (an ``edges`` list), Visual Genome relation counts
(``{subject: {object: {predicate: count}}}``), ``<s> <p> <o>`` triple lines (ALOOF), CSV/TSV tables
with named columns and pandas DataFrames, and RDF through rdflib (:mod:`kgnav.knowledge.rdf`).
Gzip is transparent. ``errors="skip"`` counts bad rows and goes on; ``errors="strict"`` raises a
:class:`kgnav.errors.DataFormatError` naming ``file:line``.

Examples:
    >>> import io
    >>> row = ("/a/[/r/AtLocation/,/c/en/cup/,/c/en/kitchen/]\t/r/AtLocation\t/c/en/cup\t/c/en/kitchen\t"
    ...        '{"dataset": "/d/conceptnet/4/en", "weight": 2.0}\n')
    >>> b = GraphBuilder()
    >>> report = read_conceptnet(io.StringIO(row + "not a row\n"), b, source="toy.csv")
    >>> report.rows, report.bad, b.build().facts("cup")[0].weight
    (1, 1, 2.0)
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import re
import zlib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal

from kgnav.errors import ConfigError, DataFormatError, DataNotFound
from kgnav.knowledge.aliases import AliasMap
from kgnav.knowledge.builder import GraphBuilder
from kgnav.knowledge.labels import normalize, parse_node, relation_name

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Errors",
    "LoadReport",
    "open_text",
    "read_alias_file",
    "read_conceptnet",
    "read_conceptnet_jsonld",
    "read_dataframe",
    "read_table",
    "read_triple_lines",
    "read_vg_relations",
    "read_vocab_synonyms",
]

Errors = Literal["strict", "skip"]


@dataclass
class LoadReport:
    """What a loader did: rows kept, bad rows skipped, rows filtered out (language, external URLs)."""

    source: str
    rows: int = 0
    bad: int = 0
    filtered: int = 0
    first_bad: list[str] = field(default_factory=list)

    def bad_row(self, errors: Errors, line: int, message: str) -> None:
        """Count (or, strict, raise for) a bad row."""
        if errors == "strict":
            raise DataFormatError(message, source=self.source, line=line, fix='fix the row, or load with errors="skip"')
        self.bad += 1
        if len(self.first_bad) < 5:
            self.first_bad.append(f"{self.source}:{line}: {message}")


def open_text(path: str | Path) -> IO[str]:
    """Open a text file for reading, gunzipping ``.gz`` files transparently.

    Undecodable bytes become U+FFFD; a corrupt gzip stream raises :class:`DataFormatError` when read.
    """
    p = Path(path)
    if not p.is_file():
        raise DataNotFound(p, what="knowledge file")
    with p.open("rb") as fh:
        magic = fh.read(2)
    if magic == b"\x1f\x8b":
        return io.TextIOWrapper(io.BufferedReader(_CheckedGzip(p)), encoding="utf-8", errors="replace")
    return p.open(encoding="utf-8", errors="replace")


class _CheckedGzip(io.RawIOBase):
    """A gzip stream whose corruption surfaces as a typed, located error."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._inner = gzip.open(path, "rb")  # noqa: SIM115 (closed by close())

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        try:
            data = self._inner.read(len(buffer))
        except (OSError, EOFError, zlib.error) as err:
            raise DataFormatError(f"corrupt gzip data ({err})", source=self.path, fix="re-download the file") from None
        buffer[: len(data)] = data
        return len(data)

    def close(self) -> None:
        self._inner.close()
        super().close()


def _check_errors(errors: str) -> Errors:
    if errors not in ("strict", "skip"):
        raise ConfigError("errors", errors, fix='use "strict" or "skip"')
    return errors  # type: ignore[return-value]


def read_conceptnet(
    stream: Iterable[str],
    builder: GraphBuilder,
    *,
    source: str = "<stream>",
    lang: str | None = "en",
    keep_external: bool = False,
    errors: Errors = "skip",
    progress: bool = False,
) -> LoadReport:
    """Read ConceptNet 5 assertion rows: edge URI, relation, start, end, JSON info (tab-separated).

    Args:
        stream: Lines of the dump.
        builder: Where edges go.
        source: File name for messages.
        lang: Keep edges whose ends are both in this language (``None``: every language).
        keep_external: Keep edges to external URLs (``/r/ExternalURL`` to DBpedia, WordNet, ...).
        errors: ``"skip"`` (count bad rows) or ``"strict"`` (raise on the first).
        progress: Show a progress bar.

    A row is bad when it has other than five columns, its JSON column is not an object, or it has no
    numeric ``weight``.
    """
    errors = _check_errors(errors)
    report = LoadReport(source)
    node_cache: dict[str, int] = {}  # URI -> entity id, or -1 when filtered out
    rel_cache: dict[str, int] = {}
    prefix = f"/c/{lang}/" if lang else None
    lines: Iterable[str] = stream
    if progress:
        from tqdm import tqdm

        lines = tqdm(stream, desc=f"loading {Path(source).name}", unit=" rows", mininterval=0.5)
    add = builder.appender()
    number = _NUMBER.match
    cache_get = node_cache.get
    keep_prov = builder.provenance
    rows = filtered = 0
    for lineno, line in enumerate(lines, start=1):
        parts = line.rstrip("\r\n").split("\t")
        if len(parts) != 5:
            if line.strip():
                report.bad_row(errors, lineno, f"expected 5 tab-separated columns, found {len(parts)}")
            continue
        _, rel_uri, start, end, info = parts
        k = info.rfind('"weight":')
        found = number(info, k + 9) if k >= 0 and info[:1] == "{" and info[-1:] == "}" else None
        if found is None:
            report.bad_row(errors, lineno, _info_problem(info))
            continue
        h = cache_get(start, -2)
        if h == -2:
            h = node_cache[start] = _node(builder, start, prefix, keep_external)
        t = cache_get(end, -2)
        if t == -2:
            t = node_cache[end] = _node(builder, end, prefix, keep_external)
        if h < 0 or t < 0:
            filtered += 1
            continue
        r = rel_cache.get(rel_uri)
        if r is None:
            r = rel_cache[rel_uri] = builder.relation(relation_name(rel_uri))
        if keep_prov:
            d = info.find('"dataset": "')
            add(h, r, t, float(found.group(1)), info[d + 12 : info.find('"', d + 12)] if d >= 0 else "", info)
        else:
            add(h, r, t, float(found.group(1)), "", "")
        rows += 1
    report.rows, report.filtered = rows, filtered
    return report


_NUMBER = re.compile(r"[\t\n\f\r ]*(-?[0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?)")
r"""A weight after ``"weight":``. The space before it is RE2's ``\s`` (ASCII, no ``\v``), as the Arrow reader
(:mod:`kgnav.knowledge.conceptnet_fast`) matches it: Python's ``\s`` would also take U+0085 and the
other Unicode spaces, and the two readers would disagree on such a row."""


def _info_problem(info: str) -> str:
    if not (info.startswith("{") and info.endswith("}")):
        return f"JSON column is not an object: {info[:40]!r}"
    return "JSON column has no numeric 'weight'"


def _node(builder: GraphBuilder, uri: str, prefix: str | None, external: bool) -> int:
    """Entity id of a node URI, or -1 when the language filter or the external-URL rule drops it."""
    if "://" in uri:
        return builder.entity(uri) if external else -1
    if prefix is not None and not uri.startswith(prefix):
        return -1
    label, lang, pos, sense = parse_node(uri)
    return builder.entity(label, lang, pos, sense)


def read_conceptnet_jsonld(
    data: Mapping[str, Any],
    builder: GraphBuilder,
    *,
    source: str = "<json>",
    lang: str | None = "en",
    errors: Errors = "skip",
) -> LoadReport:
    """Read a ConceptNet JSON-LD API response (``{"edges": [...]}``)."""
    errors = _check_errors(errors)
    report = LoadReport(source)
    edges = data.get("edges") if isinstance(data, Mapping) else None
    if not isinstance(edges, list):
        raise DataFormatError("no 'edges' list: not a ConceptNet JSON-LD response", source=source)
    for k, edge in enumerate(edges):
        try:
            start, end, rel = edge["start"]["@id"], edge["end"]["@id"], edge["rel"]["@id"]
            weight = float(edge["weight"])
        except (KeyError, TypeError, ValueError):
            report.bad_row(errors, k, f"edge {k} lacks start/end/rel '@id' or a numeric weight")
            continue
        ends = [parse_node(start), parse_node(end)]
        if lang and any(e.lang != lang for e in ends):
            report.filtered += 1
            continue
        h = builder.entity(*ends[0])
        t = builder.entity(*ends[1])
        info = json.dumps({k2: edge[k2] for k2 in ("license", "sources", "surfaceText") if k2 in edge}, sort_keys=True)
        builder.add_ids(h, builder.relation(relation_name(rel)), t, weight, str(edge.get("dataset", "")), info)
        report.rows += 1
    return report


def read_vg_relations(
    data: Mapping[str, Any], builder: GraphBuilder, *, source: str = "<json>", errors: Errors = "skip"
) -> LoadReport:
    """Read Visual Genome relation counts ``{subject: {object: {predicate: count}}}``; weight = count."""
    errors = _check_errors(errors)
    report = LoadReport(source)
    if not isinstance(data, Mapping):
        raise DataFormatError("expected {subject: {object: {predicate: count}}}", source=source)
    for k, (subject, objects) in enumerate(data.items()):
        if not isinstance(objects, Mapping):
            report.bad_row(errors, k, f"subject {subject!r} maps to {type(objects).__name__}, not an object")
            continue
        for obj, predicates in objects.items():
            if not isinstance(predicates, Mapping):
                report.bad_row(errors, k, f"{subject!r} -> {obj!r} is not a {{predicate: count}} object")
                continue
            for predicate, count in predicates.items():
                if not isinstance(count, int | float) or isinstance(count, bool):
                    report.bad_row(errors, k, f"count of {subject!r} {predicate!r} {obj!r} is {count!r}")
                    continue
                builder.add(subject, predicate, obj, float(count), dataset="visual_genome")
                report.rows += 1
    return report


def read_triple_lines(
    stream: Iterable[str], builder: GraphBuilder, *, source: str = "<stream>", errors: Errors = "skip"
) -> LoadReport:
    """Read ``<subject> <predicate> <object>`` lines (ALOOF's triples); weight 1."""
    errors = _check_errors(errors)
    report = LoadReport(source)
    for lineno, line in enumerate(stream, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        parts = [p.strip() for p in text.rstrip(" .").split("> <")]
        if len(parts) != 3 or not (parts[0].startswith("<") and parts[2].endswith(">")):
            report.bad_row(errors, lineno, f"expected '<s> <p> <o>', got {text[:60]!r}")
            continue
        builder.add(parts[0][1:], parts[1], parts[2][:-1], 1.0, dataset=Path(source).name)
        report.rows += 1
    return report


def read_table(
    path: str | Path,
    builder: GraphBuilder,
    *,
    head: str = "head",
    relation: str = "relation",
    tail: str = "tail",
    weight: str | None = "weight",
    sep: str | None = None,
    errors: Errors = "skip",
) -> LoadReport:
    """Read a CSV/TSV file with a header row naming the head, relation, tail (and weight) columns.

    The separator is a tab for ``.tsv`` files and a comma otherwise unless ``sep`` is given. Lines
    starting with ``#`` are comments.
    """
    errors = _check_errors(errors)
    source = str(path)
    report = LoadReport(source)
    delimiter = sep or ("\t" if source.endswith((".tsv", ".tsv.gz")) else ",")
    with open_text(path) as fh:
        rows = (line for line in fh if not line.startswith("#"))
        reader = csv.DictReader(rows, delimiter=delimiter)
        missing = [c for c in (head, relation, tail) if c not in (reader.fieldnames or [])]
        if missing:
            raise DataFormatError(
                f"no column {missing[0]!r} in header {reader.fieldnames}",
                source=source,
                line=1,
                fix="name the columns with head=, relation=, tail=",
            )
        for row in reader:
            lineno = reader.line_num
            try:
                w = float(row[weight]) if weight and row.get(weight) not in (None, "") else 1.0
            except ValueError:
                report.bad_row(errors, lineno, f"weight {row[weight]!r} is not a number")  # type: ignore[index]
                continue
            if not row[head] or not row[tail] or not row[relation]:
                report.bad_row(errors, lineno, "empty head, relation or tail")
                continue
            builder.add(row[head], row[relation], row[tail], w, dataset=Path(source).name)
            report.rows += 1
    return report


def read_dataframe(
    frame: pd.DataFrame,
    builder: GraphBuilder,
    *,
    head: str = "head",
    relation: str = "relation",
    tail: str = "tail",
    weight: str | None = "weight",
) -> LoadReport:
    """Read a pandas DataFrame with head / relation / tail (/ weight) columns."""
    report = LoadReport("<DataFrame>")
    for col in (head, relation, tail):
        if col not in frame.columns:
            raise DataFormatError(f"no column {col!r} in {list(frame.columns)}", source="<DataFrame>")
    weights = frame[weight].astype(float) if weight and weight in frame.columns else [1.0] * len(frame)
    for h, r, t, w in zip(frame[head].astype(str), frame[relation].astype(str), frame[tail].astype(str), weights):
        builder.add(h, r, t, float(w))
        report.rows += 1
    return report


def read_alias_file(path: str | Path, aliases: AliasMap | None = None, *, relations: bool = False) -> AliasMap:
    """Read a Visual Genome alias file: ``canonical,alias[,alias...]`` per line.

    Args:
        path: ``object_alias.txt`` or ``predicate_alias.txt`` style file.
        aliases: Map to add to (a new one when omitted).
        relations: The file lists relation (predicate) aliases.
    """
    out = aliases or AliasMap()
    with open_text(path) as fh:
        for line in fh:
            names = [n.strip() for n in line.strip().split(",") if n.strip()]
            for alias in names[1:]:
                (out.add_relation if relations else out.add)(alias, names[0])
    return out


def read_vocab_synonyms(path: str | Path, aliases: AliasMap | None = None) -> tuple[list[str], AliasMap]:
    """Read a detector vocabulary (one class a line, synonyms after commas): classes and their aliases."""
    out = aliases or AliasMap()
    classes = []
    with open_text(path) as fh:
        for line in fh:
            names = [normalize(n) for n in line.strip().split(",") if n.strip()]
            if names:
                classes.append(names[0])
                for alias in names[1:]:
                    out.add(alias, names[0])
    return classes, out


def iter_lines(path: str | Path) -> Iterator[str]:
    """Lines of a (possibly gzipped) text file."""
    with open_text(path) as fh:
        yield from fh
