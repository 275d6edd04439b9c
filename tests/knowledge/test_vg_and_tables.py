"""Visual Genome files, alias files, detector vocabularies, triple lines and tables."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from kgnav.errors import DataFormatError
from kgnav.knowledge import GraphBuilder, load
from kgnav.knowledge.aliases import AliasMap
from kgnav.knowledge.loaders import LoadReport, read_alias_file, read_dataframe, read_vocab_synonyms


def test_vg_relation_counts(knowledge_data_dir: Path) -> None:
    path = knowledge_data_dir / "hspnav_vg_relations" / "matterport3D_rels.json"
    raw = json.loads(path.read_text())
    reports: list[LoadReport] = []
    kg = load(path, reports=reports)
    expected = sum(len(preds) for objs in raw.values() for preds in objs.values())
    assert reports[0].rows == expected
    subject = next(iter(raw))
    obj, preds = next(iter(raw[subject].items()))
    pred, count = next(iter(preds.items()))
    assert (subject, pred, obj, float(count)) in kg.facts(subject)


def test_alias_files(knowledge_data_dir: Path) -> None:
    aliases = read_alias_file(knowledge_data_dir / "vg_predicate_alias" / "predicate_alias.txt", relations=True)
    assert aliases.canonical_relation("next to") == "near"
    objects = read_alias_file(knowledge_data_dir / "vg150_sgg" / "object_alias.txt")
    assert objects.canonical("savers") == "saver"
    path = knowledge_data_dir / "hspnav_vg_relations" / "matterport3D_rels.json"
    kg = load(path, aliases=aliases)
    assert "next to" not in kg.relations and "near" in kg.relations
    assert kg.facts("table", relation="next to") == kg.facts("table", relation="near")


def test_detector_vocabulary(knowledge_data_dir: Path) -> None:
    classes, _ = read_vocab_synonyms(knowledge_data_dir / "vg1600_bottomup" / "objects_vocab.txt")
    assert len(classes) == 1600
    assert len(set(classes)) == 1600


def test_aloof_triples(knowledge_data_dir: Path) -> None:
    path = knowledge_data_dir / "aloof_conceptnet56_household" / "selected_triples_label.txt"
    reports: list[LoadReport] = []
    kg = load(path, reports=reports)
    assert reports[0].rows + reports[0].bad == sum(1 for line in path.read_text().splitlines() if line.strip())
    assert ("hose", "locatedAt", "garage", 1.0) in kg.facts("hose")


def test_tables_and_dataframes(tmp_path: Path) -> None:
    path = tmp_path / "facts.tsv"
    path.write_text("head\trelation\ttail\tweight\ncup\tAtLocation\tkitchen\t2\nmug\tAtLocation\tkitchen\tx\n")
    reports: list[LoadReport] = []
    kg = load(path, format="csv", reports=reports)
    assert kg.facts("cup")[0].weight == 2.0
    assert reports[0].bad == 1
    with pytest.raises(DataFormatError, match=r"facts.tsv:3: weight 'x'"):
        load(path, format="csv", errors="strict")
    bad = tmp_path / "nohead.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(DataFormatError, match="no column 'head'"):
        load(bad, format="csv")
    b = GraphBuilder(aliases=AliasMap({"mug": "cup"}))
    read_dataframe(pd.DataFrame({"head": ["mug"], "relation": ["on"], "tail": ["table"], "weight": [1.5]}), b)
    assert b.build().facts("cup")[0] == ("cup", "on", "table", 1.5)


def test_sgg_dicts(knowledge_data_dir: Path) -> None:
    from kgnav.knowledge.vg import load_sgg_dicts

    vocab = load_sgg_dicts(knowledge_data_dir / "vg150_sgg" / "VG-SGG-dicts-with-attri.json")
    assert (len(vocab.objects), len(vocab.predicates), len(vocab.attributes)) == (151, 51, 201)
    assert vocab.objects[0] == "__background__" and vocab.object_index("airplane") == 1
    assert vocab.predicate_count["on"] == 712_409 and vocab.object_count["man"] == 54_659
    listed = (knowledge_data_dir / "vg150_sgg" / "object_list.txt").read_text().splitlines()
    assert set(vocab.objects[1:]) == {line.strip() for line in listed}


def test_sgg_dicts_bad(tmp_path: Path) -> None:
    from kgnav.knowledge.vg import load_sgg_dicts

    path = tmp_path / "d.json"
    path.write_text(json.dumps({"label_to_idx": {"a": 1, "b": 1}}))
    with pytest.raises(DataFormatError, match="repeated"):
        load_sgg_dicts(path)
