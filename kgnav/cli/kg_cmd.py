"""``kgnav kg``: load, inspect, query and derive priors from knowledge graphs (no torch on any path)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from kgnav.cli.args import count, number

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``kg`` and its subcommands."""
    kg = sub.add_parser("kg", help="knowledge graphs: load, stats, query, sparql, priors")
    kg_sub = kg.add_subparsers(dest="kg_command", metavar="KG_COMMAND", required=True)

    p = kg_sub.add_parser("load", help="load knowledge files and save them as a store")
    p.add_argument("sources", nargs="+", help="ConceptNet dumps, JSON-LD, VG relation counts, RDF, CSV/TSV, triples")
    p.add_argument("--out", required=True, help="store folder to write (atomically)")
    _source_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-provenance", action="store_true", help="drop per-edge source records (less memory)")
    p.set_defaults(handler=run_load)

    p = kg_sub.add_parser("stats", help="entity, relation and edge counts")
    p.add_argument("source")
    _source_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=run_stats)

    p = kg_sub.add_parser("query", help="facts of one entity, heaviest first")
    p.add_argument("source")
    p.add_argument("term", help="entity label, e.g. 'dining table'")
    p.add_argument("--rel", help="only this relation (short name, e.g. AtLocation)")
    p.add_argument("--dir", choices=["out", "in", "both"], default="out")
    p.add_argument("--top", type=count(1), help="at most K facts")
    p.add_argument("--min-weight", type=number())
    _source_options(p)
    p.add_argument("--json", action="store_true", help="a JSON list of {head, relation, tail, weight}")
    p.set_defaults(handler=run_query)

    p = kg_sub.add_parser("sparql", help="run a SPARQL SELECT (prefixes kge: entities, kgr: relations)")
    p.add_argument("source")
    p.add_argument("query")
    p.add_argument("--engine", choices=["auto", "rdflib", "oxigraph"], default="auto")
    _source_options(p)
    p.set_defaults(handler=run_sparql)

    p = kg_sub.add_parser("priors", help="object-room prior P(room | object) as JSON")
    p.add_argument("source")
    p.add_argument("--rooms", nargs="+", help="room vocabulary (default: entities that IsA room)")
    p.add_argument("--alpha", type=number(0.0), default=1.0, help="Laplace smoothing")
    p.add_argument("--out", required=True)
    _source_options(p)
    p.set_defaults(handler=run_priors)


def _source_options(p: argparse.ArgumentParser) -> None:
    from kgnav.registry import names

    p.add_argument("--format", choices=["auto", *names("format"), "store"], default="auto")
    p.add_argument("--lang", default="en", help="ConceptNet language filter ('all' for none)")
    p.add_argument("--errors", choices=["skip", "strict"], default="skip")


def _load(args: argparse.Namespace, sources: list[str], progress: bool = False) -> Any:
    from kgnav.knowledge import load

    reports: list[Any] = []
    kg = load(
        sources,
        format=args.format,
        lang=None if args.lang == "all" else args.lang,
        errors=args.errors,
        progress=progress,
        reports=reports,
        provenance=not getattr(args, "no_provenance", False),
    )
    return kg, reports


def run_load(args: argparse.Namespace) -> int:
    """``kgnav kg load``."""
    from kgnav.knowledge.persist import check_store_folder, save

    check_store_folder(args.out)  # before the sources are read, not after
    kg, reports = _load(args, args.sources, progress=not args.quiet)
    for r in reports:
        print(f"{r.source}: {r.rows} rows, {r.bad} bad rows skipped, {r.filtered} filtered", file=sys.stderr)
        for example in r.first_bad[:3]:
            print(f"  {example}", file=sys.stderr)
    save(kg, args.out)
    stats = kg.stats()
    print(
        f"saved {args.out}: {stats['entities']} entities, {stats['relations']} relations, "
        f"{stats['edges']} edges ({stats['merged']} duplicates merged)"
    )
    return 0


def run_stats(args: argparse.Namespace) -> int:
    """``kgnav kg stats``."""
    kg, _ = _load(args, [args.source])
    stats = kg.stats()
    if args.json:
        print(json.dumps(stats))
    else:
        for k, v in stats.items():
            print(f"{k:>10}: {v}")
    return 0


def run_query(args: argparse.Namespace) -> int:
    """``kgnav kg query``."""
    kg, _ = _load(args, [args.source])
    facts = kg.facts(args.term, relation=args.rel, direction=args.dir, min_weight=args.min_weight, top=args.top)
    if args.json:
        print(json.dumps(facts.to_json()))
    else:
        for f in facts:
            print(f"{f.head}\t{f.relation}\t{f.tail}\t{f.weight:g}")
    return 0


def run_sparql(args: argparse.Namespace) -> int:
    """``kgnav kg sparql``."""
    from kgnav.errors import DataFormatError
    from kgnav.knowledge.rdf import sparql

    kg, _ = _load(args, [args.source])
    try:
        rows = sparql(kg, args.query, engine=args.engine)
    except (SyntaxError, ValueError) as err:
        raise DataFormatError(f"bad SPARQL query: {str(err).splitlines()[0][:200]}", source="QUERY") from None
    for row in rows:
        print(json.dumps(row))
    return 0


def run_priors(args: argparse.Namespace) -> int:
    """``kgnav kg priors``."""
    from pathlib import Path

    from kgnav.knowledge.priors import object_room_prior

    kg, _ = _load(args, [args.source])
    prior = object_room_prior(kg, rooms=args.rooms, alpha=args.alpha)
    Path(args.out).write_text(json.dumps(prior.to_dict()))
    print(f"wrote {args.out}: {len(prior.objects)} objects x {len(prior.rooms)} rooms")
    return 0
