"""The examples run as tests."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

from kgnav.paths import REPO_ROOT

EXAMPLES = REPO_ROOT / "examples"


def run_example(name: str, *args: str) -> object:
    argv = sys.argv
    sys.argv = [name, *args]
    try:
        return runpy.run_path(str(EXAMPLES / name), run_name="example")["main"](list(args))
    finally:
        sys.argv = argv


def test_score_predictions_toy(capsys: pytest.CaptureFixture[str]) -> None:
    summary = run_example("score_predictions.py")
    assert isinstance(summary, dict) and summary["sr"] == 0.0  # "stop early" is printed last
    assert "shortest path" in capsys.readouterr().out


def test_score_predictions_real(mp3d_dir: Path) -> None:
    summary = run_example("score_predictions.py", "--connectivity", str(mp3d_dir), "--scan", "17DRP5sb8fy")
    assert isinstance(summary, dict)


def test_query_knowledge(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_example("query_knowledge.py")
    assert isinstance(result, dict) and result["edges"] == result["pyg_edges"]
    assert "P(room | toilet)" in capsys.readouterr().out


def test_explore_house(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "house.png"
    results = run_example("explore_house.py", "--episodes", "20", "--out", str(png))
    assert isinstance(results, dict) and results["knowledge"]["sr"] > results["random"]["sr"]
    assert png.is_file() and "rooms:" in capsys.readouterr().out


def test_reverie_baselines(mp3d_dir: Path, vln_dir: Path) -> None:
    table = run_example("reverie_baselines.py", "--episodes", "60")
    assert isinstance(table, dict) and table["oracle"]["sr"] == 1.0
    assert table["random"]["sr"] < table["frontier"]["sr"]


def test_train_azhp_tiny(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scores = run_example("train_azhp_tiny.py", "--iterations", "3", "--out", str(tmp_path / "run"))
    assert isinstance(scores, dict) and set(scores) == {"azhp", "random"}
    assert (tmp_path / "run" / "zones.png").is_file() and (tmp_path / "run" / "COMPLETE").is_file()
    assert "trained 3 updates" in capsys.readouterr().out


def test_subgoal_client(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("fastapi", reason="the service needs FastAPI: pip install 'kgnav[serve]'")
    pytest.importorskip("uvicorn", reason="the service needs uvicorn: pip install 'kgnav[serve]'")
    result = run_example("subgoal_client.py", "--steps", "12")
    assert isinstance(result, dict) and sum(result["reasons"].values()) == result["steps"] <= 12
    assert "the service's reasons" in capsys.readouterr().out
