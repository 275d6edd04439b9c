"""Bad input as a new user types it: one line on stderr naming the flag, the value and the fix, exit code 2.

The numbers a flag takes are checked by the parser itself, before torch or any environment is imported;
the rest are checked before the work they would spoil (training, a rollout, a load of the sources).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from kgnav.cli import main


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "Traceback" not in err, err
    return err


def _exit(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """A parser error: one line with the flag's name, not argparse's usage block."""
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "usage:" not in err, err
    return err


PARSER_CASES = {
    "episodes 1e9": (
        ["run", "--env", "house", "--planner", "random", "--episodes", "1000000000", "--out", "P"],
        "argument --episodes: 1000000000 is out of range: give 1..1,000,000",
    ),
    "episodes text": (["run", "--env", "house", "--planner", "random", "--episodes", "all", "--out", "P"], "whole"),
    "run threads 0": (["run", "--env", "house", "--planner", "random", "--threads", "0", "--out", "P"], "--threads"),
    "miss rate 2": (["run", "--env", "house", "--planner", "random", "--miss-rate", "2", "--out", "P"], "<= 1"),
    "max hops 0": (["run", "--env", "asknav", "--planner", "random", "--max-hops", "0", "--out", "P"], "--max-hops"),
    "port 99999": (["serve", "--port", "99999"], "argument --port: 99999 is out of range: give 1..65,535"),
    "port -1": (["serve", "--port", "-1"], "argument --port: -1 is out of range"),
    "top -1": (["kg", "query", "knowledge", "bed", "--top", "-1"], "argument --top: -1 is out of range"),
    "unknown flag": (
        ["run", "--env", "house", "--planner", "random", "--out", "P", "--fast"],
        "unrecognized arguments",
    ),
    "world": (
        ["run", "--env", "grid", "--world", "envx", "--planner", "random", "--out", "P"],
        "--world: invalid choice",
    ),
}

TRAIN_CASES = {
    "lr nan": (["train", "azhp", "--lr", "nan"], "bad value for lr: nan"),
    "lr negative": (["train", "azhp", "--lr", "-0.001"], "bad value for lr: -0.001"),
    "threads 0": (["train", "akcr", "--threads", "0"], "bad value for threads: 0"),
    "batch 0": (["train", "azhp", "--batch", "0"], "bad value for batch: 0"),
    "ray one process": (["train", "azhp", "--ray", "local"], "bad value for ray: 'local'; Ray places the processes"),
    "envs 0": (["train", "hspnav", "--envs", "0"], "bad value for envs: 0"),
    "train houses 0": (["train", "smcn", "--train-houses", "0"], "bad value for train_houses: 0"),
    "minutes 0": (["train", "sfodnav", "--minutes", "0"], "bad value for minutes: 0"),
    "gamma 1": (["train", "sfodnav", "--gamma", "1"], "bad value for gamma: 1"),
    "iterations 0": (["train", "hspnav", "--iterations", "0"], "bad value for iterations: 0"),
    "episodes text": (["train", "azhp", "--episodes", "many"], "Error parsing --episodes"),
    "variant": (["train", "azhp", "--variant", "best"], "invalid choice 'best' for argument '--variant'"),
    "env": (["train", "azhp", "--env", "hous"], "invalid choice 'hous' for argument '--env'"),
    "device": (["train", "smcn", "--device", "gpu"], "bad value for device: 'gpu'"),
    "unknown flag": (["train", "akcr", "--hiden", "16"], "Unrecognized options: --hiden"),
    "no out": (["train", "azhp", "--iterations", "3"], "Missing from kgnav train azhp: --out"),
}


@pytest.mark.parametrize("case", TRAIN_CASES, ids=list(TRAIN_CASES))
def test_a_bad_training_option_is_one_line_before_any_setup(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv, message = TRAIN_CASES[case]
    out = tmp_path / "run"
    err = _exit(capsys, [*argv, *([] if case == "no out" else ["--out", str(out)])])
    assert message in err and err.startswith(f"kgnav train {argv[1]}: error:") and not out.exists()


@pytest.mark.parametrize("case", PARSER_CASES, ids=list(PARSER_CASES))
def test_a_bad_number_is_refused_by_the_parser_in_one_line(case: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv, message = PARSER_CASES[case]
    err = _exit(capsys, argv)
    assert message in err and "--help" in err


def test_the_parser_refuses_before_torch_is_imported() -> None:
    code = (
        "import sys\nfrom kgnav.cli import main\n"
        "rc = main(['run', '--env', 'house', '--planner', 'random', '--episodes', '0', '--out', 'R'])\n"
        "assert 'torch' not in sys.modules, 'torch imported'\nraise SystemExit(rc)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 2 and "--episodes" in done.stderr and "torch imported" not in done.stderr, done.stderr


def test_a_learned_planner_needs_a_run_and_a_fixed_one_takes_none(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "p.json")
    err = _one_line(capsys, ["run", "--env", "house", "--planner", "azhp", "--out", out])
    assert "--checkpoint" in err and "kgnav train azhp" in err
    err = _one_line(
        capsys, ["run", "--env", "house", "--planner", "random", "--checkpoint", str(tmp_path), "--out", out]
    )
    assert "takes no run" in err
    err = _one_line(capsys, ["run", "--env", "house", "--out", out])
    assert "--planner" in err and "--checkpoint RUN" in err
    assert not Path(out).exists()


def test_eval_of_an_empty_predictions_list(toy_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "empty.json"
    empty.write_text("[]")
    argv = ["eval", "--connectivity", str(toy_dir / "toyhouse.json"), "--annotations", str(toy_dir / "toy_r2r.json")]
    err = _one_line(capsys, [*argv, "--predictions", str(empty)])
    assert str(empty) in err and "holds no predictions" in err


def test_kg_load_into_a_file_reads_nothing_and_keeps_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from kgnav.paths import REPO_ROOT

    afile = tmp_path / "notes.txt"
    afile.write_text("mine\n")
    err = _one_line(capsys, ["kg", "load", str(REPO_ROOT / "knowledge" / "household.tsv"), "--out", str(afile)])
    assert "this is a file" in err and afile.read_text() == "mine\n"


def test_kg_query_top_keeps_every_fact_it_is_asked_for(capsys: pytest.CaptureFixture[str]) -> None:
    from kgnav.paths import REPO_ROOT

    source = str(REPO_ROOT / "knowledge" / "household.tsv")
    assert main(["kg", "query", source, "bed", "--json"]) == 0
    every = json.loads(capsys.readouterr().out)
    assert len(every) >= 3
    assert main(["kg", "query", source, "bed", "--json", "--top", str(len(every))]) == 0
    assert json.loads(capsys.readouterr().out) == every


def test_an_evaluation_split_the_env_lacks_is_refused_before_training(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = [
        "train",
        "azhp",
        "--pretrain-iterations",
        "0",
        "--env",
        "house",
        "--iterations",
        "1",
        "--out",
        str(out),
        "--quiet",
    ]
    err = _one_line(capsys, [*argv, "--eval", "val_seen"])
    assert "env house has one evaluation split, val" in err
    assert not out.exists()  # nothing was trained


def test_akcr_evaluation_splits_are_checked_before_training(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    err = _one_line(capsys, ["train", "akcr", "--iterations", "1", "--out", str(out), "--eval", "val_unsen"])
    assert "val_unsen" in err and "val_seen" in err and not out.exists()


def test_serve_on_a_port_in_use_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("uvicorn", reason="the service needs: pip install 'kgnav[serve]'")
    pytest.importorskip("fastapi", reason="the service needs: pip install 'kgnav[serve]'")
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        err = _one_line(capsys, ["serve", "--port", str(port)])
    assert f"bad value for --port: {port}" in err and "a free port" in err


def test_a_planner_on_an_env_it_cannot_act_in_is_refused_before_the_env_is_built(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _one_line(capsys, ["run", "--env", "grid", "--planner", "akcr", "--checkpoint", str(tmp_path), "--out", "p"])
    assert "--planner akcr acts on asknav tasks: --env asknav" in err and "%" not in err  # no progress bar
