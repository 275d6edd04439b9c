"""Run folders as a user meets them: bad checkpoints and another system's run get one line and exit 2."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

from kgnav.cli import main

torch = pytest.importorskip("torch")


@pytest.fixture(scope="module")
def azhp_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("azhp") / "run"
    assert (
        main(
            [
                "train",
                "azhp",
                "--env",
                "house",
                "--iterations",
                "1",
                "--batch",
                "2",
                "--dim",
                "32",
                "--episodes",
                "20",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    return out


def _bad_files(root: Path, azhp_run: Path) -> dict[str, Path]:
    whole = (azhp_run / "checkpoint.pt").read_bytes()
    files = {
        "empty": b"",
        "truncated": whole[: len(whole) // 2],
        "garbage": bytes(range(256)) * 8,
        "text": b"weights of my model\n",
        "code": pickle.dumps(print),  # a pickle that would call a function on load
    }
    out = {}
    for name, data in files.items():
        folder = root / name
        folder.mkdir()
        (folder / "checkpoint.pt").write_bytes(data)
        out[name] = folder
    return out


def _one_line_error(capsys: pytest.CaptureFixture[str], code: int) -> str:
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("kind", ["empty", "truncated", "garbage", "text", "code"])
def test_a_bad_checkpoint_is_one_line_naming_the_file(
    kind: str, azhp_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _bad_files(tmp_path, azhp_run)[kind]
    code = main(
        [
            "run",
            "--env",
            "house",
            "--planner",
            "azhp",
            "--checkpoint",
            str(folder),
            "--episodes",
            "1",
            "--out",
            str(tmp_path / "p.json"),
            "--quiet",
        ]
    )
    err = _one_line_error(capsys, code)
    assert str(folder / "checkpoint.pt") in err and "not a readable AZHP checkpoint" in err


def test_another_systems_run_is_refused_by_name(
    azhp_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            "run",
            "--env",
            "objectnav",
            "--actions",
            "subgoal",
            "--planner",
            "hspnav",
            "--checkpoint",
            str(azhp_run),
            "--episodes",
            "1",
            "--out",
            str(tmp_path / "p.json"),
            "--quiet",
        ]
    )
    err = _one_line_error(capsys, code)
    assert "`kgnav train azhp` run" in err and "--planner azhp" in err


def test_training_into_another_systems_run_or_a_file_touches_nothing(
    azhp_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = {p.name: p.read_bytes() for p in azhp_run.iterdir() if p.is_file()}
    code = main(["train", "hspnav", "--iterations", "1", "--out", str(azhp_run), "--quiet"])
    assert "holds a `kgnav train azhp` run" in _one_line_error(capsys, code)
    assert {p.name: p.read_bytes() for p in azhp_run.iterdir() if p.is_file()} == before
    afile = tmp_path / "notes.txt"
    afile.write_text("mine\n")
    for argv in (
        ["train", "azhp", "--env", "house", "--iterations", "1", "--out", str(afile), "--quiet"],
        ["train", "smcn", "--iterations", "1", "--out", str(afile), "--quiet"],
    ):
        assert "this is a file" in _one_line_error(capsys, main(argv))
    assert afile.read_text() == "mine\n"


def test_a_run_records_its_system_and_loads_without_pickled_code(azhp_run: Path) -> None:
    config = json.loads((azhp_run / "config.json").read_text())
    assert config["system"] == "azhp" and config["kgnav"]
    saved = torch.load(azhp_run / "checkpoint.pt", weights_only=True)  # tensors and plain values only
    assert saved["system"] == "azhp" and {"model", "optimizer", "rng", "state"} <= set(saved)
