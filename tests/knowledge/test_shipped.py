"""The shipped household knowledge base meets its contract."""

from __future__ import annotations

from kgnav.knowledge import default_knowledge

SPATIAL = {"on", "in", "near", "next to", "under"}


def test_coverage_and_weights() -> None:
    kg = default_knowledge()
    facts = kg.facts_of(range(kg.num_edges))
    located = [f for f in facts if f.relation == "AtLocation"]
    assert len({f.head for f in located}) >= 150
    rooms = {f.head for f in facts if f.relation == "IsA" and f.tail == "room"}
    assert len(rooms) >= 25 and {f.tail for f in located} <= rooms
    assert {f.weight for f in located} <= {1.0, 2.0, 3.0}
    relations = {f.relation for f in facts}
    assert relations >= SPATIAL and {"UsedFor", "PartOf", "HasColor"} <= relations
    assert kg.merged == 0  # written without duplicates


def test_known_facts() -> None:
    kg = default_knowledge()
    assert kg.top_k("toilet", 1, relation="AtLocation")[0].tail == "bathroom"
    assert ("pillow", "on", "bed", 2.0) in kg.facts("pillow")
    assert kg.facts("towel", relation="HasColor")[0].tail == "white"
