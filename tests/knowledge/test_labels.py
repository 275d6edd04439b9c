"""Label parsing and alias maps."""

from __future__ import annotations

from kgnav.knowledge.aliases import AliasMap
from kgnav.knowledge.labels import normalize, parse_node, relation_name


def test_parse_node() -> None:
    assert parse_node("/c/en/dining_table/n/wn/artifact") == ("dining table", "en", "n", "wn/artifact")
    assert parse_node("/c/en/test") == ("test", "en", "", "")
    assert parse_node("/c/ja/テスト/n") == ("テスト", "ja", "n", "")
    assert parse_node("http://dbpedia.org/resource/Test").label == "http://dbpedia.org/resource/Test"
    assert parse_node("Kitchen_Cabinet").label == "kitchen cabinet"


def test_relation_name() -> None:
    assert relation_name("/r/AtLocation") == "AtLocation"
    assert relation_name("/r/dbpedia/genre") == "dbpedia/genre"
    assert relation_name(" on ") == "on"


def test_normalize() -> None:
    assert normalize("  Kitchen#Cabinet ") == "kitchen cabinet"


def test_alias_map_is_reversible() -> None:
    aliases = AliasMap({"dining table": "table", "Tables": "table"}, relations={"inside of": "in"})
    assert aliases.canonical("dining_table") == "table"
    assert aliases.canonical("chair") == "chair"
    assert aliases.canonical_relation("Inside  Of") == "in"
    assert aliases.canonical_relation("on") == "on"
    assert aliases.originals("table") == {"dining table", "tables"}
    assert AliasMap.from_dict(aliases.to_dict()).canonical("tables") == "table"
