"""The triple store: merge rule, every query against brute force, seeded walks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.errors import NodeNotFound, NoPathError
from kgnav.knowledge import GraphBuilder, KnowledgeGraph
from kgnav.knowledge.aliases import AliasMap

NAMES = [f"n{i}" for i in range(8)]
RELS = ["AtLocation", "UsedFor", "on"]
triples = st.lists(
    st.tuples(st.sampled_from(NAMES), st.sampled_from(RELS), st.sampled_from(NAMES), st.floats(0.1, 5.0)),
    min_size=1,
    max_size=60,
)


def build(rows: list[tuple[str, str, str, float]]) -> KnowledgeGraph:
    b = GraphBuilder()
    for h, r, t, w in rows:
        b.add(h, r, t, w, info=f"{h}|{r}|{t}|{w}")
    return b.build()


def merged_truth(rows: list[tuple[str, str, str, float]]) -> dict[tuple[str, str, str], float]:
    best: dict[tuple[str, str, str], float] = {}
    for h, r, t, w in rows:
        best[(h, r, t)] = max(w, best.get((h, r, t), -1.0))
    return best


@settings(max_examples=80, deadline=None)
@given(
    triples,
    st.sampled_from(NAMES),
    st.sampled_from([None, *RELS]),
    st.sampled_from(["out", "in", "both"]),
    st.one_of(st.none(), st.floats(0.1, 5.0)),
)
def test_facts_match_brute_force(rows, term, rel, direction, min_weight) -> None:  # type: ignore[no-untyped-def]
    kg = build(rows)
    truth = merged_truth(rows)
    assert kg.num_edges == len(truth)
    assert kg.merged == len(rows) - len(truth)
    if term not in kg:
        with pytest.raises(NodeNotFound):
            kg.facts(term)
        return
    if rel is not None and rel not in kg.relations:
        with pytest.raises(NodeNotFound, match="use one of"):
            kg.facts(term, relation=rel)
        return
    got = kg.facts(term, relation=rel, direction=direction, min_weight=min_weight)  # type: ignore[arg-type]
    expected = [
        (h, r, t, w)
        for (h, r, t), w in truth.items()
        if (rel is None or r == rel)
        and (min_weight is None or w >= min_weight)
        and ((direction in ("out", "both") and h == term) or (direction in ("in", "both") and t == term))
    ]
    if direction == "both":  # a self loop appears once per direction
        expected += [(h, r, t, w) for (h, r, t, w) in expected if h == t == term]
    assert sorted(got) == sorted(expected)
    weights = [f.weight for f in got]
    assert weights == sorted(weights, reverse=True)


@settings(max_examples=40, deadline=None)
@given(triples, st.sampled_from(NAMES), st.integers(1, 6))
def test_top_k_are_heaviest(rows, term, k) -> None:  # type: ignore[no-untyped-def]
    kg = build(rows)
    if term not in kg:
        return
    top = kg.top_k(term, k)
    everything = kg.facts(term)
    assert len(top) == min(k, len(everything))
    assert [f.weight for f in top] == sorted((f.weight for f in everything), reverse=True)[:k]


def test_merge_keeps_max_weight_and_unions_provenance() -> None:
    b = GraphBuilder()
    b.add("cup", "AtLocation", "kitchen", 1.0, dataset="a", info="row-a")
    b.add("cup", "AtLocation", "kitchen", 3.0, dataset="b", info="row-b")
    b.add("cup", "AtLocation", "kitchen", 2.0, dataset="a", info="row-a")
    kg = b.build()
    assert kg.merged == 2
    assert kg.facts("cup")[0].weight == 3.0
    assert kg.provenance is not None
    prov = kg.provenance.of(0)
    assert prov["dataset"] == "b"
    assert prov["records"] == ["row-b", "row-a"]


def test_neighbourhood_path_subgraph_walks() -> None:
    kg = build(
        [
            ("cup", "AtLocation", "kitchen", 3.0),
            ("kitchen", "next to", "hall", 1.0),
            ("hall", "next to", "bedroom", 1.0),
            ("cup", "on", "table", 0.5),
            ("pillow", "on", "bed", 1.0),
        ]
    )
    assert kg.neighborhood("cup", 1) == ["cup", "kitchen", "table"]
    assert set(kg.neighborhood("cup", 2)) == {"cup", "kitchen", "table", "hall"}
    path = kg.relation_path("cup", "bedroom")
    assert [(f.head, f.tail) for f in path] == [("cup", "kitchen"), ("kitchen", "hall"), ("hall", "bedroom")]
    with pytest.raises(NoPathError):
        kg.relation_path("cup", "pillow")
    with pytest.raises(NoPathError):
        kg.relation_path("cup", "bedroom", relations=["AtLocation"])
    sub = kg.subgraph(["cup", "kitchen", "table"], relations=["AtLocation"])
    assert sub.facts("cup") == [kg.facts("cup")[0]]
    assert sub.num_entities == 3
    walks = kg.random_walks("cup", 3, n=5, seed=7)
    assert walks == kg.random_walks("cup", 3, n=5, seed=7)
    assert all(w[0] == "cup" for w in walks)


def test_aliases_apply_at_load_and_query() -> None:
    b = GraphBuilder(aliases=AliasMap({"dining table": "table"}, relations={"inside of": "in"}))
    b.add("Dining_Table", "inside of", "dining room", 2.0)
    kg = b.build()
    assert kg.entities[0] == "table"
    assert kg.facts("dining table", relation="inside of")[0] == ("table", "in", "dining room", 2.0)
    assert kg.aliases.originals("table") >= {"dining table"}


def test_to_pandas() -> None:
    kg = build([("cup", "AtLocation", "kitchen", 3.0)])
    frame = kg.facts("cup").to_pandas()
    assert list(frame.columns) == ["head", "relation", "tail", "weight"]
    assert frame.iloc[0]["tail"] == "kitchen"


def test_non_english_keys_do_not_collide() -> None:
    b = GraphBuilder()
    b.add_ids(b.entity("test", "en"), b.relation("Synonym"), b.entity("test", "fr"), 1.0)
    kg = b.build()
    assert set(kg.entities) == {"test", "test@fr"}
    assert np.asarray(kg.attrs["lang"]).tolist() == ["en", "fr"]


@settings(max_examples=60, deadline=None)
@given(triples, st.sampled_from(NAMES), st.integers(0, 3), st.sampled_from([None, *RELS]))
def test_neighbourhood_matches_networkx(rows, term, hops, rel) -> None:  # type: ignore[no-untyped-def]
    import networkx as nx

    kg = build(rows)
    if term not in kg or (rel is not None and rel not in kg.relations):
        return
    g = nx.Graph()
    g.add_node(term)
    g.add_edges_from((h, t) for h, r, t, _ in rows if rel is None or r == rel)
    expected = nx.single_source_shortest_path_length(g, term, cutoff=hops)
    got = kg.neighborhood(term, hops, relation=rel)
    assert got[0] == term and len(got) == len(set(got))
    assert set(got) == set(expected)
    assert [expected[v] for v in got] == sorted(expected[v] for v in got)
