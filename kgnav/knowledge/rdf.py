"""RDF both ways (rdflib), and SPARQL over a knowledge graph (rdflib, or pyoxigraph when installed).

Entities become IRIs ``urn:kgnav:e:<label>``, relations ``urn:kgnav:r:<name>`` (characters other than
ASCII letters, digits, ``-`` and ``_`` written as ``.XX`` UTF-8 hex, so RDF/XML can name them);
edge weights travel as RDF-star-free reification only when asked (``weights=True``: a
``urn:kgnav:Fact`` node with ``subject``/``predicate``/``object``/``weight``). Reading RDF takes any
triple: the local name of an IRI (after ``#`` or the last ``/``, percent-decoded, ``_`` as space) or a
literal's text is the label; a reified ``urn:kgnav:Fact`` comes back with its weight.

Examples:
    >>> from kgnav.knowledge.builder import GraphBuilder
    >>> b = GraphBuilder(); b.add("cup", "AtLocation", "kitchen", 2.0)
    >>> g = to_rdflib(b.build(), weights=True)
    >>> round_trip = from_rdflib(g)
    >>> round_trip.facts("cup")[0]
    Fact(head='cup', relation='AtLocation', tail='kitchen', weight=2.0)
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote

from kgnav.errors import DataFormatError
from kgnav.knowledge.builder import GraphBuilder
from kgnav.knowledge.labels import normalize
from kgnav.knowledge.loaders import LoadReport
from kgnav.knowledge.store import KnowledgeGraph

if TYPE_CHECKING:
    import rdflib

__all__ = ["ENTITY", "FACT", "RELATION", "from_rdflib", "read_rdf", "sparql", "to_rdflib"]

ENTITY = "urn:kgnav:e:"
RELATION = "urn:kgnav:r:"
FACT = "urn:kgnav:Fact"
_P = {k: f"urn:kgnav:{k}" for k in ("subject", "predicate", "object", "weight")}
SUFFIX_FORMATS = {
    ".ttl": "turtle",
    ".nt": "nt",
    ".rdf": "xml",
    ".owl": "xml",
    ".xml": "xml",
    ".n3": "n3",
    ".jsonld": "json-ld",
    ".trig": "trig",
    ".nq": "nquads",
}


def _encode(name: str) -> str:
    """A name as an XML-safe local name: ASCII letters, digits, ``-`` and ``_`` kept, others ``.XX``."""
    out = []
    for ch in name:
        if ch.isascii() and (ch.isalnum() or ch in "-_"):
            out.append(ch)
        else:
            out.extend(f".{b:02X}" for b in ch.encode("utf-8"))
    return "".join(out)


def _decode_name(text: str) -> str:
    raw = bytearray()
    i = 0
    while i < len(text):
        if text[i] == "." and i + 2 < len(text) and all(c in "0123456789ABCDEF" for c in text[i + 1 : i + 3]):
            raw.append(int(text[i + 1 : i + 3], 16))
            i += 3
        else:
            raw.extend(text[i].encode("utf-8"))
            i += 1
    return raw.decode("utf-8", errors="replace")


def _iri(prefix: str, name: str) -> str:
    return prefix + _encode(name)


def to_rdflib(kg: KnowledgeGraph, *, weights: bool = False) -> rdflib.Graph:
    """An ``rdflib.Graph`` with one triple per edge (and, with ``weights``, a reified weighted fact)."""
    import rdflib

    g = rdflib.Graph()
    g.bind("kge", ENTITY)
    g.bind("kgr", RELATION)
    ents, rels = kg.entities, kg.relations
    rdf_type = rdflib.RDF.type
    for e in range(kg.num_edges):
        s = rdflib.URIRef(_iri(ENTITY, ents[kg.head[e]]))
        p = rdflib.URIRef(_iri(RELATION, rels[kg.rel[e]]))
        o = rdflib.URIRef(_iri(ENTITY, ents[kg.tail[e]]))
        g.add((s, p, o))
        if weights:
            fact = rdflib.BNode()
            g.add((fact, rdf_type, rdflib.URIRef(FACT)))
            g.add((fact, rdflib.URIRef(_P["subject"]), s))
            g.add((fact, rdflib.URIRef(_P["predicate"]), p))
            g.add((fact, rdflib.URIRef(_P["object"]), o))
            g.add((fact, rdflib.URIRef(_P["weight"]), rdflib.Literal(float(kg.weight[e]))))
    return g


def _label(term: Any) -> str:
    import rdflib

    text = str(term)
    if isinstance(term, rdflib.Literal):
        return normalize(text)
    for prefix in (ENTITY, RELATION):
        if text.startswith(prefix):
            return _decode_name(text[len(prefix) :])
    local = text.rsplit("#", 1)[-1].rsplit("/", 1)[-1] if "#" in text or "/" in text else text.rsplit(":", 1)[-1]
    return normalize(unquote(local))


def _relation(term: Any) -> str:
    text = str(term)
    if text.startswith(RELATION):
        return _decode_name(text[len(RELATION) :])
    local = text.rsplit("#", 1)[-1].rsplit("/", 1)[-1]
    return unquote(local)


def from_rdflib(graph: rdflib.Graph, builder: GraphBuilder | None = None) -> KnowledgeGraph:
    """A :class:`KnowledgeGraph` from an ``rdflib.Graph`` (reified kgnav facts keep their weights)."""
    b = builder or GraphBuilder()
    _read_graph(graph, b, LoadReport("<rdflib.Graph>"))
    return b.build()


def _read_graph(graph: rdflib.Graph, builder: GraphBuilder, report: LoadReport) -> None:
    import rdflib

    fact_type = rdflib.URIRef(FACT)
    facts = set(graph.subjects(rdflib.RDF.type, fact_type))
    weights: dict[tuple[Any, Any, Any], float] = {}
    for fact in facts:
        parts = [graph.value(fact, rdflib.URIRef(_P[k])) for k in ("subject", "predicate", "object", "weight")]
        if None not in parts:
            weights[(parts[0], parts[1], parts[2])] = float(parts[3])  # type: ignore[arg-type]
    for s, p, o in graph:
        if s in facts:
            continue
        builder.add(_label(s), _relation(p), _label(o), weights.get((s, p, o), 1.0), dataset="rdf")
        report.rows += 1


def read_rdf(path: str | Path, builder: GraphBuilder, rdf_format: str | None = None) -> LoadReport:
    """Parse an RDF file (Turtle, N-Triples, RDF/XML, JSON-LD, ...) with rdflib into ``builder``."""
    import rdflib

    p = Path(path)
    fmt = rdf_format or SUFFIX_FORMATS.get(p.suffix.lower())
    report = LoadReport(str(p))
    graph = rdflib.Graph()
    try:
        graph.parse(str(p), format=fmt)
    except Exception as err:  # rdflib raises many parser-specific types
        line = getattr(err, "lines", None) or getattr(err, "line", None)
        raise DataFormatError(
            f"not valid {fmt or 'RDF'}: {str(err).splitlines()[0][:200]}",
            source=p,
            line=line if isinstance(line, int) else None,
            fix="check the file's syntax, or pass the right --format",
        ) from None
    _read_graph(graph, builder, report)
    return report


def sparql(kg: KnowledgeGraph, query: str, *, engine: str = "auto") -> list[dict[str, str]]:
    """Run a SPARQL SELECT over ``kg``; rows map variable names to labels (IRIs decoded).

    Args:
        kg: The graph.
        query: A SELECT query; prefixes ``kge:`` (entities) and ``kgr:`` (relations) are predefined.
        engine: ``"rdflib"``, ``"oxigraph"`` (pyoxigraph, much faster on large graphs) or ``"auto"``
            (oxigraph when installed).
    """
    prologue = f"PREFIX kge: <{ENTITY}>\nPREFIX kgr: <{RELATION}>\n"
    use_ox = engine == "oxigraph"
    if engine == "auto":
        try:
            import pyoxigraph  # noqa: F401

            use_ox = True
        except ImportError:
            use_ox = False
    if use_ox:
        return _sparql_oxigraph(kg, prologue + query)
    rows = to_rdflib(kg).query(prologue + query)
    names = [str(v) for v in rows.vars or []]
    return [{n: _decode(v) for n, v in zip(names, row, strict=True) if v is not None} for row in rows]  # type: ignore[arg-type]


def oxigraph_store(kg: KnowledgeGraph) -> Any:
    """A ``pyoxigraph.Store`` holding ``kg``'s triples (bulk-loaded as N-Triples)."""
    import pyoxigraph

    store = pyoxigraph.Store()
    ents = [f"<{_iri(ENTITY, e)}>" for e in kg.entities]
    rels = [f"<{_iri(RELATION, r)}>" for r in kg.relations]
    lines = "\n".join(
        f"{ents[h]} {rels[r]} {ents[t]} ."
        for h, r, t in zip(kg.head.tolist(), kg.rel.tolist(), kg.tail.tolist(), strict=True)
    )
    store.bulk_load(lines.encode(), format=pyoxigraph.RdfFormat.N_TRIPLES)
    return store


def _sparql_oxigraph(kg: KnowledgeGraph, query: str) -> list[dict[str, str]]:
    store = kg.__dict__.get("_oxigraph")
    if store is None:  # built once per graph, then reused by every query
        store = kg.__dict__["_oxigraph"] = oxigraph_store(kg)
    solutions = store.query(query)
    names = [v.value for v in solutions.variables]
    out = []
    for solution in solutions:
        row = {}
        for name in names:
            term = solution[name]
            if term is not None:
                row[name] = _decode(term.value)
        out.append(row)
    return out


def _decode(value: Any) -> str:
    text = str(value)
    for prefix in (ENTITY, RELATION):
        if text.startswith(prefix):
            return _decode_name(text[len(prefix) :])
    return text
