"""AKCR-AH's graphs over the 1,600 VG detector classes: the vocabulary, KG^E, A^I's start, label mapping."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kgnav.errors import DataFormatError, DataNotFound
from kgnav.knowledge import GraphBuilder
from kgnav.knowledge.detector_graphs import (
    DetectorVocabulary,
    build_detector_graphs,
    gcn_normalise,
    load_conceptnet_dumps,
    load_detector_vocabulary,
    map_labels,
)


def test_gcn_normalisation_is_symmetric_with_self_loops() -> None:
    a = np.array([[0, 2.0, 0], [0, 0, 0], [0, 0, 0]])
    n = gcn_normalise(a).toarray()
    assert np.allclose(n, n.T)
    # A + Aᵀ + I: degrees 3, 3, 1
    assert np.isclose(n[0, 1], 2 / 3) and np.isclose(n[2, 2], 1.0) and np.isclose(n[0, 0], 1 / 3)


def test_external_graph_from_top_k_facts() -> None:
    b = GraphBuilder()
    for k, tail in enumerate(["kitchen", "table", "sink", "shelf", "mug", "cupboard"]):
        b.add("cup", "AtLocation", tail, 6.0 - k)  # six facts: the weakest is cut by top-5
    b.add("table", "RelatedTo", "cup", 1.0)
    vocab = DetectorVocabulary(["cup", "table", "mug", "yolk"], {"tumbler": "cup"})
    g = build_detector_graphs(vocab, b.build(), top_k=5)
    assert g.nodes[:4] == ["cup", "table", "mug", "yolk"]
    assert set(g.nodes[4:]) == {"kitchen", "sink", "shelf"}  # class tails reuse the class node; cupboard cut
    assert g.isolated == ["yolk"] and g.matched == 3
    assert g.weights[(0, 1)] == 5.0 and (0, g.nodes.index("kitchen")) in g.weights
    assert g.internal.shape == (4, 4) and g.internal[0, 1] > 0 and g.internal[0, 2] > 0 and g.internal[0, 3] == 0
    assert np.allclose(g.external.toarray(), g.external.toarray().T)


def test_vg1600_and_conceptnet(knowledge_data_dir: Path) -> None:
    vocab = load_detector_vocabulary(knowledge_data_dir / "vg1600_bottomup" / "objects_vocab.txt")
    assert len(vocab.classes) == 1600 and vocab.synonyms["fridge"] == "refrigerator"
    g = build_detector_graphs(vocab, load_conceptnet_dumps(knowledge_data_dir))
    assert len(g.nodes) > 1600 and g.matched > 1000
    assert 0 < len(g.isolated) < 600  # classes no fact touches stay, counted
    assert str(len(g.isolated)) in g.report()
    labels = map_labels(["fridge", "toasters", "easy chair", "nothing like it"], vocab, {"easy chair": ["chair"]})
    assert labels.classes[0] == vocab.classes.index("refrigerator")
    assert labels.how == {"fridge": "name", "toasters": "singular", "easy chair": "mp3d:chair"}
    assert labels.classes[2] == vocab.classes.index("chair")
    assert labels.unmapped == ["nothing like it"] and labels.classes[3] == -1


def test_bad_vocabularies(tmp_path: Path) -> None:
    with pytest.raises(DataNotFound, match="vg1600_bottomup"):
        load_detector_vocabulary(tmp_path / "objects_vocab.txt")
    with pytest.raises(DataNotFound, match="AtLocation.csv"):
        load_conceptnet_dumps(tmp_path)
    twice = tmp_path / "twice.txt"
    twice.write_text("cup\nmug,cup\n")
    with pytest.raises(DataFormatError, match=r"twice.txt.*2") as err:
        load_detector_vocabulary(twice, expected=None)
    assert "first on line 1" in str(err.value)
    short = tmp_path / "short.txt"
    short.write_text("cup\nmug\n")
    with pytest.raises(DataFormatError, match="2 classes"):
        load_detector_vocabulary(short)
    assert load_detector_vocabulary(short, expected=2).classes == ["cup", "mug"]
