"""The ``kgnav`` CLI: eval end to end, one-line errors with exit code 2, no torch on light paths."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from kgnav.cli import main


def kgnav(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "kgnav.cli", *args], capture_output=True, text=True, check=False)


def toy_args(toy_dir: Path, predictions: Path | None = None) -> list[str]:
    return [
        "eval",
        "--connectivity",
        str(toy_dir / "toyhouse.json"),
        "--annotations",
        str(toy_dir / "toy_r2r.json"),
        "--predictions",
        str(predictions or toy_dir / "toy_predictions.json"),
    ]


def test_eval_json(toy_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*toy_args(toy_dir), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"sr", "osr", "spl", "ne", "tl", "ndtw", "sdtw", "cls", "n", "missing"}
    assert out["n"] == 3 and out["missing"] == 0
    assert out["sr"] == pytest.approx(2 / 3)
    assert all(0.0 <= out[k] <= 1.0 for k in ("sr", "osr", "spl", "ndtw", "sdtw", "cls"))


def test_eval_table(toy_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(toy_args(toy_dir)) == 0
    out = capsys.readouterr().out
    assert "SR" in out and "66.67" in out


@pytest.mark.parametrize(
    ("preds", "message"),
    [
        ([{"instr_id": "1_0", "trajectory": ["kitchen_a", "hall_b"]}], "instr_id '1_0', step 1: moves from"),
        ([{"instr_id": "1_0", "trajectory": ["kitchen_a", "attic"]}], "step 1: trajectory viewpoint 'attic'"),
        ([{"instr_id": "7_0", "trajectory": ["kitchen_a"]}], "instr_id '7_0': is not an instruction"),
        ("not json", "not valid JSON"),
    ],
)
def test_bad_predictions_one_line_exit_2(toy_dir: Path, tmp_path: Path, preds: object, message: str) -> None:
    path = tmp_path / "preds.json"
    path.write_text(preds if isinstance(preds, str) else json.dumps(preds))
    proc = kgnav(*toy_args(toy_dir, path))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert str(path) in lines[0] and message in lines[0]


def test_strict_fails_on_missing(toy_dir: Path, tmp_path: Path) -> None:
    path = tmp_path / "preds.json"
    path.write_text(json.dumps([{"instr_id": "1_0", "trajectory": ["kitchen_a"]}]))
    assert kgnav(*toy_args(toy_dir, path), "--json").returncode == 0
    proc = kgnav(*toy_args(toy_dir, path), "--strict")
    assert proc.returncode == 2 and "no prediction" in proc.stderr


def test_help_and_eval_do_not_import_torch(toy_dir: Path) -> None:
    code = (
        "import sys, contextlib, io\n"
        "from kgnav.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    main({toy_args(toy_dir)!r})\n"
        "    try:\n"
        "        main(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_the_parser_imports_neither_numpy_nor_scipy() -> None:
    """``kgnav eval`` forks its predictions reader right after parsing: before numpy / scipy cost their 0.3 s."""
    code = (
        "import sys\n"
        "from kgnav.cli import build_parser\n"
        "build_parser()\n"
        "heavy = sorted(m for m in ('numpy', 'scipy', 'torch', 'pandas') if m in sys.modules)\n"
        "assert not heavy, heavy\n"
        "import kgnav.graph\n"
        "assert kgnav.graph.NavGraph.__name__ == 'NavGraph' and 'numpy' in sys.modules  # loaded on first use\n"
        "try:\n"
        "    kgnav.graph.NoSuchThing\n"
        "except AttributeError as err:\n"
        "    assert 'NoSuchThing' in str(err)\n"
        "else:\n"
        "    raise AssertionError('no AttributeError')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_real_reverie_eval(scans: object, vln_dir: Path, mp3d_dir: Path, tmp_path: Path) -> None:
    records = json.loads((vln_dir / "REVERIE_v2_val_seen.json").read_text())[:20]
    preds = [{"instr_id": f"{r['id']}_0", "trajectory": r["path"], "pred_objid": r["objId"]} for r in records]
    ann = tmp_path / "ann.json"
    ann.write_text(json.dumps(records))
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps(preds))
    proc = kgnav(
        "eval",
        "--connectivity",
        str(mp3d_dir),
        "--annotations",
        str(ann),
        "--predictions",
        str(pred),
        "--objects",
        str(vln_dir / "REVERIE_objects_by_viewpoint.json"),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["sr"] == 1.0 and out["rgs"] == 1.0 and out["n"] == 20
    assert out["missing"] == sum(len(r["instructions"]) for r in records) - 20


def test_finish_returns_in_process_and_the_console_script_still_prints(toy_dir: Path) -> None:
    from kgnav.cli import finish

    assert finish(3) == 3  # called through main(): no early exit
    proc = kgnav(*toy_args(toy_dir))  # python -m kgnav.cli: leaves through os._exit after flushing
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0].split()[:2] == ["SR", "OSR"] and "scored" in proc.stdout
