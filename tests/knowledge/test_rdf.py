"""RDF <-> store <-> PyG round trips; SPARQL engines agree."""

from __future__ import annotations

from pathlib import Path

import pytest

from kgnav.errors import DataFormatError
from kgnav.knowledge import default_knowledge, load
from kgnav.knowledge.convert import from_pyg, to_hetero, to_networkx, to_pyg, to_scipy
from kgnav.knowledge.rdf import from_rdflib, sparql, to_rdflib


def all_facts(kg):  # type: ignore[no-untyped-def]
    return sorted(kg.facts_of(range(kg.num_edges)))


def test_rdf_round_trip_with_weights(tmp_path: Path) -> None:
    kg = default_knowledge()
    graph = to_rdflib(kg, weights=True)
    assert all_facts(from_rdflib(graph)) == all_facts(kg)
    for fmt, suffix in (("turtle", ".ttl"), ("nt", ".nt"), ("xml", ".rdf"), ("json-ld", ".jsonld")):
        path = tmp_path / f"kb{suffix}"
        graph.serialize(path, format=fmt)
        assert all_facts(load(path)) == all_facts(kg), fmt


def test_foreign_rdf(tmp_path: Path) -> None:
    path = tmp_path / "foreign.ttl"
    path.write_text(
        '@prefix ex: <http://example.org/> .\nex:Coffee_Mug ex:locatedIn ex:Kitchen .\nex:Coffee_Mug ex:label "Mug" .\n'
    )
    kg = load(path)
    assert ("coffee mug", "locatedIn", "kitchen", 1.0) in kg.facts("coffee mug")
    assert "mug" in kg
    broken = tmp_path / "broken.ttl"
    broken.write_text("@prefix ex: <http://example.org/> .\nex:a ex:b \n")
    with pytest.raises(DataFormatError, match="broken.ttl.*not valid turtle"):
        load(broken)


def test_pyg_and_networkx_round_trips() -> None:
    kg = default_knowledge()
    data = to_pyg(kg)
    assert data.edge_index.shape == (2, kg.num_edges)
    assert all_facts(from_pyg(data)) == all_facts(kg)
    g = to_networkx(kg)
    assert g.number_of_edges() == kg.num_edges
    assert g["pillow"]["bedroom"]["AtLocation"]["weight"] == 3.0
    assert to_scipy(kg, "AtLocation").nnz == sum(1 for f in all_facts(kg) if f.relation == "AtLocation")
    rooms = {f.tail for f in all_facts(kg) if f.relation == "AtLocation"}
    hetero = to_hetero(kg, {r: "room" for r in rooms}, default="object")
    store = hetero["object", "AtLocation", "room"]
    assert store.edge_index.shape[1] == to_scipy(kg, "AtLocation").nnz


@pytest.mark.parametrize("engine", ["rdflib", "oxigraph"])
def test_sparql_engines(engine: str) -> None:
    pytest.importorskip(
        "pyoxigraph", reason="install kgnav[kg] for the oxigraph engine"
    ) if engine == "oxigraph" else None
    kg = default_knowledge()
    rows = sparql(kg, "SELECT ?o WHERE { ?o kgr:AtLocation kge:bathroom }", engine=engine)
    expected = {f.head for f in kg.facts("bathroom", relation="AtLocation", direction="in")}
    assert {r["o"] for r in rows} == expected
