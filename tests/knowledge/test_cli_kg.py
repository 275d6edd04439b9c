"""``kgnav kg``: load, stats, query, sparql, priors; one-line errors; no torch on these paths."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from kgnav.paths import REPO_ROOT

KB = str(REPO_ROOT / "knowledge" / "household.tsv")


def kgnav(*args: str) -> subprocess.CompletedProcess[str]:
    code = (
        "import sys; from kgnav.cli import main; rc = main(sys.argv[1:]); "
        "assert 'torch' not in sys.modules, 'torch imported'; raise SystemExit(rc)"
    )
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=False)


def test_load_stats_query(tmp_path: Path, knowledge_data_dir: Path) -> None:
    store = tmp_path / "store"
    src = knowledge_data_dir / "aloof_conceptnet56_household"
    proc = kgnav(
        "kg", "load", str(src / "AtLocation.csv"), str(src / "UsedFor.csv"), KB, "--out", str(store), "--quiet"
    )
    assert proc.returncode == 0, proc.stderr
    assert "AtLocation.csv: 7697 rows" in proc.stderr
    stats = json.loads(kgnav("kg", "stats", str(store), "--json").stdout)
    assert set(stats) >= {"entities", "relations", "edges"}
    out = kgnav("kg", "query", str(store), "pillow", "--rel", "AtLocation", "--top", "3", "--json")
    facts = json.loads(out.stdout)
    assert len(facts) == 3 and set(facts[0]) == {"head", "relation", "tail", "weight"}
    assert [f["weight"] for f in facts] == sorted((f["weight"] for f in facts), reverse=True)
    assert facts[0]["tail"] == "bedroom"


def test_query_a_file_directly() -> None:
    proc = kgnav("kg", "query", KB, "bed", "--dir", "in", "--rel", "on")
    assert proc.returncode == 0
    assert "pillow\ton\tbed\t2" in proc.stdout


def test_sparql_and_priors(tmp_path: Path) -> None:
    proc = kgnav("kg", "sparql", KB, "SELECT ?room WHERE { kge:toilet kgr:AtLocation ?room }")
    assert [json.loads(line)["room"] for line in proc.stdout.splitlines()] == ["bathroom"]
    out = tmp_path / "prior.json"
    assert kgnav("kg", "priors", KB, "--rooms", "kitchen", "bathroom", "--out", str(out)).returncode == 0
    prior = json.loads(out.read_text())
    assert prior["rooms"] == ["kitchen", "bathroom"]
    assert all(abs(sum(row) - 1) < 1e-9 for row in prior["p_room_given_object"])


def test_errors_are_one_line() -> None:
    for args, message in (
        (("kg", "query", KB, "unicorn"), "unknown node 'unicorn'"),
        (("kg", "stats", "/nonexistent.csv"), "not found"),
        (("kg", "sparql", KB, "SELEKT nonsense"), "bad SPARQL query"),
    ):
        proc = kgnav(*args)
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr
