"""Placing a task vocabulary in houses: shipped knowledge, ConceptNet, the Matterport3D category mapping."""

from __future__ import annotations

from pathlib import Path

import pytest

from kgnav.errors import DataFormatError, DataNotFound
from kgnav.knowledge import GraphBuilder, default_knowledge, load
from kgnav.knowledge.placement import place_labels, read_category_mapping, singulars


def test_each_source_in_order_and_nothing_dropped() -> None:
    b = GraphBuilder()
    b.add("cup", "AtLocation", "kitchen", 2.0)
    b.add("shelf", "AtLocation", "study", 1.0)
    b.add("shelf", "AtLocation", "kitchen", 3.0)
    kg = b.build()
    cn = GraphBuilder()
    cn.add("book", "AtLocation", "shelf", 4.0)  # through a receptacle the shipped knowledge places
    cn.add("kettle", "AtLocation", "kitchen", 1.0)  # straight to a room
    cn.add("kettle", "AtLocation", "cup", 0.0)
    p = place_labels(
        ["books", "kettle", "armchair", "sock", "thing"],
        ["kitchen", "study"],
        kg,
        cn.build(),
        {"armchair": ["chair", "cup"], "thing": ["objects"]},
    )
    assert p.sources == {"books": "conceptnet", "kettle": "conceptnet", "armchair": "mp3d:cup"}
    assert p.left_out == ["sock", "thing"]  # "objects" is a catch-all class: not inherited
    assert p.counts.tolist() == [[3.0, 1.0], [1.0, 0.0], [2.0, 0.0]]  # 4 spread over shelf's rooms 3:1
    assert "3 of 5 labels placeable" in p.report() and "sock" in p.report().splitlines()[-1]


def test_singulars() -> None:
    assert singulars("towels") == ["towels", "towel"]
    assert "shelf" in singulars("shelves") and "box" in singulars("boxes") and singulars("glass") == ["glass"]


def test_asknav_labels_mostly_placeable(knowledge_data_dir: Path) -> None:
    from kgnav.envs.asknav_tasks import hanna_vocabulary
    from kgnav.envs.house import HousePriors

    vocab = hanna_vocabulary(knowledge_data_dir / "vnla_hanna_labels")
    assert vocab is not None
    kg = default_knowledge()
    cn = load([knowledge_data_dir / "aloof_conceptnet56_household" / "AtLocation.csv"])
    mapping = read_category_mapping(knowledge_data_dir / "matterport3d_metadata" / "category_mapping.tsv")
    p = place_labels(vocab[0], HousePriors(kg).rooms, kg, cn, mapping)
    assert len(p.labels) >= 200  # the shipped knowledge alone places 86
    assert sorted(p.labels + p.left_out) == sorted(vocab[0])  # every label accounted for
    assert (p.counts.sum(axis=1) > 0).all()
    kinds = {s.split(":")[0] for s in p.sources.values()}
    assert kinds == {"shipped", "conceptnet", "mp3d"}


def test_bad_category_files(tmp_path: Path) -> None:
    with pytest.raises(DataNotFound, match="category_mapping.tsv"):
        read_category_mapping(tmp_path / "missing.tsv")
    bad = tmp_path / "mapping.tsv"
    bad.write_text("index\traw_category\n1\twall\n")
    with pytest.raises(DataFormatError, match=r"mapping.tsv.*1"):
        read_category_mapping(bad)
