"""``kgnav run`` -> ``kgnav eval`` chains; ``kgnav demo`` and ``kgnav render`` write pictures without torch."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from kgnav.cli import main


def test_run_then_eval_on_houses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pred.json"
    assert main(["run", "--env", "house", "--planner", "oracle", "--episodes", "12", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "oracle" in printed and out.is_file() and len(json.loads(out.read_text())) == 12
    scenes = tmp_path / "pred.scenes"
    args = [
        "eval",
        "--connectivity",
        str(scenes / "connectivity"),
        "--annotations",
        str(scenes / "annotations.json"),
        "--objects",
        str(scenes / "objects.json"),
        "--predictions",
        str(out),
        "--json",
        "--strict",
    ]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["sr"] == summary["rgs"] == 1.0 and summary["n"] == 12


def test_run_reverie_then_eval(
    tmp_path: Path, mp3d_dir: Path, vln_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "reverie.json"
    records = tmp_path / "records.csv"
    assert (
        main(
            [
                "run",
                "--env",
                "reverie",
                "--planner",
                "oracle",
                "--split",
                "val_seen",
                "--episodes",
                "30",
                "--connectivity",
                str(mp3d_dir),
                "--out",
                str(out),
                "--records",
                str(records),
                "--quiet",
                "--workers",
                "2",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert records.read_text().startswith("episode,instr_id")
    assert (
        main(
            [
                "eval",
                "--connectivity",
                str(mp3d_dir),
                "--annotations",
                str(vln_dir / "REVERIE_v2_val_seen.json"),
                "--objects",
                str(vln_dir / "REVERIE_objects_by_viewpoint.json"),
                "--predictions",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["sr"] == 1.0 and summary["n"] == 30


def test_run_and_eval_measure_ne_alike_on_reverie(
    tmp_path: Path, mp3d_dir: Path, vln_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """NE is the distance to the reference path's end in both (not to the nearest viewpoint seeing the object)."""
    import pandas as pd

    out, records = tmp_path / "knowledge.json", tmp_path / "records.csv"
    run = ["run", "--env", "reverie", "--planner", "knowledge", "--split", "val_seen", "--episodes", "40"]
    assert main([*run, "--connectivity", str(mp3d_dir), "--out", str(out), "--records", str(records), "--quiet"]) == 0
    capsys.readouterr()
    evaluation = ["eval", "--connectivity", str(mp3d_dir), "--annotations", str(vln_dir / "REVERIE_v2_val_seen.json")]
    objects = ["--objects", str(vln_dir / "REVERIE_objects_by_viewpoint.json")]
    assert main([*evaluation, *objects, "--predictions", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    mine = pd.read_csv(records)
    assert summary["n"] == len(mine) == 40
    assert mine["ne"].mean() == pytest.approx(summary["ne"], abs=1e-6)
    assert mine["sr"].mean() == pytest.approx(summary["sr"], abs=1e-9)


def test_demo_without_torch(tmp_path: Path) -> None:
    png = tmp_path / "demo.png"
    code = (
        "import sys; from kgnav.cli import main; "
        f"rc = main(['demo', '--episodes', '20', '--out', {str(png)!r}]); "
        "assert 'torch' not in sys.modules, 'demo imported torch'; sys.exit(rc)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert "knowledge" in done.stdout and "random" in done.stdout and "SPL" in done.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "house.png"
    assert main(["render", "--env", "house", "--planner", "knowledge", "--episode", "2", "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000 and "wrote" in capsys.readouterr().out


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["run", "--env", "house", "--planner", "random", "--episodes", "0", "--out", str(tmp_path / "p.json")])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert err.startswith("kgnav run: error:") and "episodes" in err and "\n" not in err


def test_train_azhp_then_run_and_render(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "azhp"
    assert (
        main(
            [
                "train",
                "azhp",
                "--pretrain-iterations",
                "0",
                "--env",
                "house",
                "--variant",
                "full",
                "--iterations",
                "2",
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
    assert (
        (out / "weights.safetensors").is_file()
        and (out / "COMPLETE").is_file()
        and (out / "log.csv").read_text().count("\n") == 3
    )
    pred = tmp_path / "p.json"
    assert (
        main(
            [
                "run",
                "--env",
                "house",
                "--planner",
                "azhp",
                "--checkpoint",
                str(out),
                "--episodes",
                "4",
                "--max-steps",
                "15",
                "--out",
                str(pred),
                "--quiet",
            ]
        )
        == 0
    )
    assert len(json.loads(pred.read_text())) == 4
    lock = tmp_path / "lock.json"  # the same episodes, 3 at a time, one batched decision a step
    assert (
        main(
            [
                "run",
                "--env",
                "house",
                "--planner",
                "azhp",
                "--checkpoint",
                str(out),
                "--episodes",
                "4",
                "--max-steps",
                "15",
                "--lockstep",
                "3",
                "--out",
                str(lock),
                "--quiet",
            ]
        )
        == 0
    )
    assert json.loads(lock.read_text()) == json.loads(pred.read_text())
    assert (
        main(
            [
                "run",
                "--env",
                "house",
                "--planner",
                "frontier",
                "--episodes",
                "2",
                "--lockstep",
                "2",
                "--out",
                str(lock),
                "--quiet",
            ]
        )
        == 2
    )
    assert "one episode at a time" in capsys.readouterr().err
    png = tmp_path / "z.png"
    assert (
        main(
            [
                "render",
                "--env",
                "house",
                "--planner",
                "azhp",
                "--checkpoint",
                str(out),
                "--max-steps",
                "15",
                "--out",
                str(png),
            ]
        )
        == 0
    )
    assert (tmp_path / "z_zones.png").is_file()
    capsys.readouterr()
    assert (
        main(
            [
                "run",
                "--env",
                "house",
                "--planner",
                "azhp",
                "--checkpoint",
                str(tmp_path / "none"),
                "--episodes",
                "1",
                "--out",
                str(pred),
            ]
        )
        == 2
    )
    assert "`kgnav train azhp` run not found" in capsys.readouterr().err


def test_cli_start_up_imports_no_environment_or_torch() -> None:
    code = (
        "import sys; from kgnav.cli import build_parser; build_parser(); "
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('torch', 'gymnasium', 'matplotlib')]; "
        "assert not heavy, heavy"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr


def test_the_subgoal_layout_from_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.json"
    args = ["run", "--env", "objectnav", "--planner", "random", "--episodes", "1", "--out", str(out), "--quiet"]
    assert main([*args, "--actions", "subgoal", "--local-map", "32"]) == 0 and out.is_file()
    assert main([*args, "--local-map", "32"]) == 2  # the size of a layout it does not use
    assert "--local-map goes with --actions subgoal" in capsys.readouterr().err
    assert main(["run", "--env", "house", "--planner", "random", "--actions", "subgoal", "--out", str(out)]) == 2
    assert "subgoal is objectnav's layout" in capsys.readouterr().err


def test_objectnav_segmentation_noise_from_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--segmentation noisy is the tables' noise; --miss-rate / --confusion-rate set its rates (no AttributeError)."""
    from kgnav.cli import build_parser
    from kgnav.cli.run_cmd import _env_kwargs
    from kgnav.envs.segmentation import SegmentationNoise

    parser = build_parser()

    def noise(*flags: str) -> object:
        args = parser.parse_args(["run", "--env", "objectnav", "--planner", "random", "--out", "p", *flags])
        return _env_kwargs(args, 1).get("noise")

    assert noise() is None  # the true labels, HSPNav's +GT
    assert noise("--segmentation", "noisy") == SegmentationNoise()
    assert noise("--segmentation", "noisy", "--miss-rate", "0.2") == SegmentationNoise(miss=0.2)
    assert noise("--miss-rate", "0.1") == SegmentationNoise(confusion=0.0, flip=0.0, miss=0.1)
    out = str(tmp_path / "p.json")
    run = ["run", "--env", "objectnav", "--planner", "random", "--episodes", "1", "--max-steps", "5", "--quiet"]
    assert main([*run, "--miss-rate", "0.1", "--out", out]) == 0
    capsys.readouterr()
    assert main(["run", "--env", "house", "--planner", "random", "--segmentation", "noisy", "--out", out]) == 2
    assert "use it with --env objectnav" in capsys.readouterr().err


def test_a_grid_run_says_which_renders_and_which_sr(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert (
        main(["run", "--env", "grid", "--planner", "stop", "--episodes", "6", "--out", str(tmp_path / "p.json")]) == 0
    )
    out, err = capsys.readouterr()
    assert "the training renders (appearance seed 0)" in err and "SR_FAR" in out and "SF-ODNav's OSR" in out
    assert (
        main(
            [
                "run",
                "--env",
                "grid",
                "--planner",
                "stop",
                "--episodes",
                "6",
                "--appearance-seed",
                "1000",
                "--out",
                str(tmp_path / "q.json"),
            ]
        )
        == 0
    )
    assert "held-out renders of appearance seed 1000" in capsys.readouterr().err


def test_a_walking_budget_from_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--max-hops reaches a graph env (a global planner walks no farther than the local layout could)."""
    import json

    runs = {}
    for flags in ((), ("--max-hops", "4")):
        out = tmp_path / f"p{len(flags)}.json"
        args = ["run", "--env", "asknav", "--planner", "frontier", "--episodes", "20", "--quiet", *flags]
        assert main([*args, "--out", str(out)]) == 0
        runs[len(flags)] = [len(p["trajectory"]) - 1 for p in json.loads(out.read_text())]
    capsys.readouterr()
    assert max(runs[2]) == 4 < max(runs[0])
    assert main(["run", "--env", "grid", "--planner", "stop", "--max-hops", "5", "--out", str(tmp_path / "g")]) == 2
    assert "--max-hops: 5; a walking budget in edges is for graph envs" in capsys.readouterr().err
