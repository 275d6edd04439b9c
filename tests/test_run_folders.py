"""Run folders as a user meets them: bad or incomplete runs and another system's run get one line and exit 2.

A run folder is ``config.json``, ``weights.safetensors``, ``state.pt``, ``log.csv`` and ``COMPLETE``
(:mod:`kgnav.nn.checkpoint`); resuming one repeats its budget unless ``--extend`` grows it.
"""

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
                "--pretrain-iterations",
                "0",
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
    whole = (azhp_run / "weights.safetensors").read_bytes()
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
        (folder / "weights.safetensors").write_bytes(data)
        (folder / "COMPLETE").write_text("{}")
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
    assert str(folder / "weights.safetensors") in err and "not a readable `kgnav train azhp` run" in err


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
        [
            "train",
            "azhp",
            "--pretrain-iterations",
            "0",
            "--env",
            "house",
            "--iterations",
            "1",
            "--out",
            str(afile),
            "--quiet",
        ],
        ["train", "smcn", "--iterations", "1", "--out", str(afile), "--quiet"],
    ):
        assert "this is a file" in _one_line_error(capsys, main(argv))
    assert afile.read_text() == "mine\n"


def test_a_run_records_its_system_and_loads_without_pickled_code(azhp_run: Path) -> None:
    from safetensors import safe_open

    assert {p.name for p in azhp_run.iterdir()} >= {
        "config.json",
        "weights.safetensors",
        "state.pt",
        "log.csv",
        "COMPLETE",
    }
    config = json.loads((azhp_run / "config.json").read_text())
    assert config["system"] == "azhp" and config["kgnav"]
    with safe_open(str(azhp_run / "weights.safetensors"), framework="pt") as weights:  # no pickle at all
        meta = json.loads(weights.metadata()["kgnav"])
        assert meta["system"] == "azhp" and meta["iteration"] == meta["budget"] == 1 and len(list(weights.keys())) > 10
    saved = torch.load(azhp_run / "state.pt", weights_only=True)  # tensors and plain values only
    assert saved["system"] == "azhp" and {"optimizer", "rng", "state"} <= set(saved) and "model" not in saved


def test_a_run_of_an_older_kgnav_is_named_as_such(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "checkpoint.pt").write_bytes(b"old")
    code = main(
        ["run", "--env", "house", "--planner", "azhp", "--checkpoint", str(tmp_path), "--out", str(tmp_path / "p.json")]
    )
    assert "older kgnav" in _one_line_error(capsys, code)


TINY_AZHP = [
    "train",
    "azhp",
    "--pretrain-iterations",
    "0",
    "--env",
    "house",
    "--batch",
    "2",
    "--dim",
    "32",
    "--episodes",
    "20",
    "--quiet",
]


def test_a_cut_run_says_so_is_refused_until_finished_and_resumes_only_to_its_budget(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main([*TINY_AZHP, "--iterations", "3", "--minutes", "0.0001", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "--minutes 0.0001 cut the run at update 1 of its 3" in captured.err
    summary = json.loads(captured.out.splitlines()[-1])
    assert summary["iterations"] == 1 and summary["complete"] is False and "cut" in summary
    assert not (out / "COMPLETE").exists()
    run = ["run", "--env", "house", "--checkpoint", str(out), "--episodes", "1", "--out", str(tmp_path / "p.json")]
    err = _one_line_error(capsys, main([*run, "--quiet"]))  # --planner comes from the run's config.json
    assert "incomplete, its last update 1 of 3" in err and "--allow-partial" in err
    assert main([*run, "--quiet", "--allow-partial"]) == 0
    capsys.readouterr()
    err = _one_line_error(capsys, main([*TINY_AZHP, "--iterations", "5", "--out", str(out)]))
    assert "the run's budget is --iterations 3" in err and "--extend" in err
    err = _one_line_error(capsys, main([*TINY_AZHP, "--iterations", "2", "--extend", "--out", str(out)]))
    assert "--extend grows a budget" in err
    assert len((out / "log.csv").read_text().splitlines()) == 2  # the refusals touched nothing
    assert main([*TINY_AZHP, "--iterations", "5", "--extend", "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["iterations"] == 5 and (out / "COMPLETE").is_file()
    assert main([*TINY_AZHP, "--iterations", "5", "--out", str(out)]) == 0  # complete: nothing to do, and it says so
    assert "is complete (5 updates): nothing to train" in capsys.readouterr().err
    assert main([*run, "--quiet"]) == 0


def test_a_changed_configuration_is_refused_naming_what_differs(
    azhp_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(azhp_run, out)
    err = _one_line_error(capsys, main([*TINY_AZHP, "--iterations", "1", "--lr", "0.01", "--out", str(out)]))
    assert "differs from the run's in" in err and "lr" in err


def test_a_resume_is_checked_before_anything_is_built(
    azhp_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """config.json records the command's configuration: a different one is refused before any setup."""
    import shutil

    import kgnav.systems.azhp.learner as learner

    assert json.loads((azhp_run / "config.json").read_text())["command"]["dim"] == 32
    out = tmp_path / "copy"
    shutil.copytree(azhp_run, out)

    def no_setup(*args: object, **kwargs: object) -> None:
        raise AssertionError("the learner was set up before the resume was checked")

    monkeypatch.setattr(learner, "train_azhp", no_setup)
    err = _one_line_error(capsys, main([*TINY_AZHP, "--iterations", "1", "--lr", "0.01", "--out", str(out)]))
    assert "differs from the run's in --lr (0.0003 -> 0.01)" in err
    err = _one_line_error(capsys, main([*TINY_AZHP, "--iterations", "4", "--out", str(out)]))
    assert "the run's budget is --iterations 1" in err
    err = _one_line_error(capsys, main([*TINY_AZHP, "--iterations", "1", "--seed", "3", "--out", str(out)]))
    assert "--seed (0 -> 3)" in err
