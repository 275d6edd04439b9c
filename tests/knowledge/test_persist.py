"""Saved stores reopen identically, memory-mapped; a writer killed mid-save leaves the old store intact."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from kgnav.errors import DataNotFound
from kgnav.knowledge import GraphBuilder, default_knowledge, load
from kgnav.knowledge.persist import open_store, save


def test_round_trip(tmp_path: Path) -> None:
    kg = default_knowledge()
    save(kg, tmp_path / "kb")
    back = open_store(tmp_path / "kb")
    assert back.entities == kg.entities and back.relations == kg.relations
    for name in ("head", "rel", "tail", "weight", "out_indptr", "in_by_rel"):
        np.testing.assert_array_equal(getattr(back, name), getattr(kg, name))
    assert isinstance(back.head, np.memmap)
    assert back.facts("pillow", direction="both") == kg.facts("pillow", direction="both")
    assert load(tmp_path / "kb").stats() == kg.stats()  # load() opens stores too


def test_provenance_and_aliases_survive(tmp_path: Path, knowledge_data_dir: Path) -> None:
    kg = load(knowledge_data_dir / "conceptnet5_testdata" / "conceptnet4_flat_0.csv", lang=None)
    save(kg, tmp_path / "kb")
    back = open_store(tmp_path / "kb")
    assert back.provenance is not None and kg.provenance is not None
    assert [back.provenance.of(e) for e in range(back.num_edges)] == [kg.provenance.of(e) for e in range(kg.num_edges)]
    assert back.merged == kg.merged
    np.testing.assert_array_equal(back.attrs["lang"], kg.attrs["lang"])


def test_not_a_store(tmp_path: Path) -> None:
    with pytest.raises(DataNotFound, match="knowledge store"):
        open_store(tmp_path)


WRITER = textwrap.dedent(
    """
    import sys
    from kgnav.knowledge import GraphBuilder
    from kgnav.knowledge.persist import save
    target, = sys.argv[1:]
    version = 0
    while True:
        version += 1
        b = GraphBuilder(provenance=False)
        for i in range(60_000):
            b.add(f"e{i}", "r", f"e{(i * 7) % 60_000}", float(version))
        save(b.build(), target)
        print(version, flush=True)
    """
)


def test_killed_writer_leaves_a_complete_store(tmp_path: Path) -> None:
    target = tmp_path / "kb"
    b = GraphBuilder(provenance=False)
    b.add("seed", "r", "store", 1.0)
    save(b.build(), target)
    rng = np.random.default_rng(0)
    for _ in range(4):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        proc.stdout.readline()  # at least one full save has happened
        time.sleep(float(rng.uniform(0.0, 0.6)))  # then die somewhere inside a later save
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        kg = open_store(target)  # never a torn store
        weights = set(np.unique(kg.weight).tolist())
        assert kg.num_edges == 60_000 and len(weights) == 1


def test_save_replaces_previous(tmp_path: Path) -> None:
    for label in ("first", "second"):
        b = GraphBuilder()
        b.add(label, "r", "x", 1.0)
        save(b.build(), tmp_path / "kb")
    assert open_store(tmp_path / "kb").entities == ["second", "x"]
    assert len(list((tmp_path / "kb").glob("v-*"))) == 1
