"""The experiment runner end to end on a tiny AZHP table: runs per (row, seed), baselines, seed-paired stats."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from kgnav.paths import REPO_ROOT

RUNNER = REPO_ROOT / "experiments" / "runner.py"

TINY = """
import sys
sys.path.insert(0, {experiments!r})
from runner import Experiment, Row

EXPERIMENT = Experiment(
    system="azhp",
    train=("--env", "house", "--episodes", "12", "--iterations", "2", "--pretrain-iterations", "0",
           "--batch", "2", "--dim", "32", "--threads", "1"),
    rows={{"base": ("--variant", "base"), "full": ("--variant", "full"),
           "full again": Row(of="full", against="random")}},
    reference="base",
    seeds=(0, 1),
    evaluate=("--env", "house", "--episodes", "5", "--quiet"),
    eval_seed=3,
    baselines={{"random": ("--planner", "random")}},
    metrics=("sr", "spl"),
    snapshot_every=1,
    curve=("--env", "house", "--episodes", "3", "--quiet"),
)
"""


@pytest.mark.skipif(not RUNNER.is_file(), reason="the experiments folder is not in this checkout")
def test_a_tiny_table_trains_evaluates_and_compares_over_seeds(tmp_path: Path) -> None:
    folder = tmp_path / "tiny"
    folder.mkdir()
    (folder / "experiment.py").write_text(TINY.format(experiments=str(RUNNER.parent)))
    done = subprocess.run(
        [sys.executable, str(RUNNER), str(folder), "--jobs", "2"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    for row in ("base", "full"):
        for seed in (0, 1):
            assert (folder / "runs" / f"{row}-s{seed}" / "COMPLETE").is_file()
    res = json.loads((folder / "results.json").read_text())
    assert set(res["rows"]) == {"base", "full", "full again", "random"} and res["kind"]["random"] == "baseline"
    assert not (folder / "runs" / "full again-s0").exists()  # a row scoring another's runs trains nothing
    assert res["rows"]["full again"]["sr"]["by_seed"] == res["rows"]["full"]["sr"]["by_seed"]
    random = [(folder / "records" / f"random-s{s}.csv").read_text() for s in (0, 1)]
    floor = res["rows"]["full again"]["sr"]["vs_against"]  # read against its floor, paired by seed like Δ
    full_sr, random_sr = res["rows"]["full"]["sr"]["by_seed"], res["rows"]["random"]["sr"]["by_seed"]
    assert floor["row"] == "random"
    assert floor["over_seeds"][0] == pytest.approx(sum(full_sr[s] - random_sr[s] for s in full_sr) / 2)
    assert "vs its floor" in (folder / "table.md").read_text()
    runs = [line for line in (folder / "runner.log").read_text().splitlines() if "--planner random" in line]
    assert random[0] == random[1] and len(runs) == 1  # a fixed eval seed: one run, copied to seed 1
    full = res["rows"]["full"]["sr"]
    assert set(full["by_seed"]) == {"0", "1"} and res["rows"]["full"]["episodes"] == 5
    mean, low, high, _ = full["vs_reference"]["over_seeds"]
    by_seed = full["by_seed"]
    base = res["rows"]["base"]["sr"]["by_seed"]
    assert mean == pytest.approx(sum(by_seed[s] - base[s] for s in by_seed) / 2)
    assert low <= mean <= high or mean == low == high
    assert "vs_reference" not in res["rows"]["base"]["sr"]
    table = (folder / "table.md").read_text()
    assert "| full | learned |" in table and "| random | baseline |" in table and "paired by seed" in table
    assert (folder / "curves.png").stat().st_size > 1000
    for row in ("base", "full"):  # a learning curve: every kept snapshot scored on the training slice
        assert [u for u, _ in res["curves"][row]] == [1, 2]
        assert len(list((folder / "curves").glob(f"{row}-s*-*.csv"))) == 4
    again = subprocess.run(  # everything is there: nothing is trained or run again
        [sys.executable, str(RUNNER), str(folder)], capture_output=True, text=True, check=False
    )
    assert again.returncode == 0 and "training 0 runs" in again.stderr and "evaluating 0 runs" in again.stderr


EXPERIMENTS = sorted(p.parent.name for p in (REPO_ROOT / "experiments").glob("*/experiment.py"))


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_table_row_and_baseline_is_a_valid_command(name: str, tmp_path: Path) -> None:
    """Each row's ``kgnav train`` options parse into its system's config; each evaluation parses as ``kgnav run``."""
    sys.path.insert(0, str(RUNNER.parent))
    from runner import _jobs, load

    from kgnav.cli import build_parser
    from kgnav.registry import get
    from kgnav.systems.common import parse_config

    exp = load(REPO_ROOT / "experiments" / name)
    assert get("system", exp.system).planner is not None and exp.baselines
    first = tmp_path / "runs" / f"{next(iter(exp.rows))}-s{exp.seeds[0]}" / "snapshots"
    first.mkdir(parents=True)
    (first / "weights-000050.safetensors").touch()  # a kept snapshot: its curve point is a command too
    train, evaluate = _jobs(tmp_path, exp, exp.seeds)
    trained = [r for r in exp.rows if not exp.row(r).of]
    assert len(train) == len(trained) * len(exp.seeds)
    points = 1 if exp.curve else 0
    per_baseline = 1 if exp.eval_seed is not None else len(exp.seeds)  # a fixed seed: one run serves every seed
    assert len(evaluate) == len(exp.baselines) * per_baseline + points  # runs still to train are scored later
    for row in trained:  # once the runs are complete, rows that score another row's runs are commands too
        for seed in exp.seeds:
            (tmp_path / "runs" / f"{row}-s{seed}").mkdir(parents=True, exist_ok=True)
            (tmp_path / "runs" / f"{row}-s{seed}" / "COMPLETE").touch()
    _, evaluate = _jobs(tmp_path, exp, exp.seeds)
    assert len(evaluate) == len(exp.rows) * len(exp.seeds) + len(exp.baselines) * per_baseline + points
    config_class = get("system", exp.system).config()
    for argv in train:
        assert argv[:2] == ["train", exp.system]
        config = parse_config(config_class, argv[2:], f"kgnav train {exp.system}")
        assert config.seed in exp.seeds
    parser = build_parser()
    for argv in evaluate:
        args, extra = parser.parse_known_args(argv)
        assert not extra and args.command == "run", (argv, extra)


@pytest.mark.parametrize("name", ["azhp", "akcr", "hspnav", "sfodnav"])
def test_a_learning_curve_never_scores_the_tables_split(name: str) -> None:
    """The curve is a fixed slice of the training distribution: not the table's split, not its episodes."""
    sys.path.insert(0, str(RUNNER.parent))
    from runner import load

    exp = load(REPO_ROOT / "experiments" / name)

    def option(options: tuple[str, ...], flag: str) -> str | None:
        return options[options.index(flag) + 1] if flag in options else None

    assert exp.curve and exp.snapshot_every
    split, curve_split = option(exp.evaluate, "--split"), option(exp.curve, "--split")
    if split is not None:
        assert curve_split not in (split, "train"), (
            "held-out episodes of the seen scenes (val_seen): never the trained-on ones, nor the table's"
        )
    else:  # houses or renders drawn by a seed: the curve's are the training ones, never the table's
        assert exp.eval_seed is not None and exp.curve_seed != exp.eval_seed


def test_ratios_print_as_ratios_and_nan_episodes_leave_the_bootstrap(tmp_path: Path) -> None:
    """SF-ODNav's metrics: ``path_ratio`` (nan on failures) as a ratio, ``sr_far`` (nan for near starts) in %."""
    import importlib.util

    import pandas as pd

    spec = importlib.util.spec_from_file_location("runner_under_test", RUNNER)
    assert spec is not None and spec.loader is not None
    runner = importlib.util.module_from_spec(spec)
    sys.modules["runner_under_test"] = runner
    spec.loader.exec_module(runner)
    exp = runner.Experiment(
        system="sfodnav",
        train=(),
        rows={"a": (), "b": ()},
        reference="a",
        seeds=(0, 1),
        metrics=("sr", "sr_far", "path_ratio"),
    )
    (tmp_path / "records").mkdir()
    nan = float("nan")
    for name, sr in (("a", [1, 0, 1, 0]), ("b", [1, 1, 1, 0])):
        for seed in (0, 1):
            far = [nan, *sr[1:]]
            ratio = [1.5 if s else nan for s in sr]
            frame = {"episode": range(4), "sr": sr, "sr_far": far, "path_ratio": ratio}
            pd.DataFrame(frame).to_csv(tmp_path / "records" / f"{name}-s{seed}.csv", index=False)
    res = runner.results(tmp_path, exp, (0, 1))
    assert res["rows"]["b"]["sr_far"]["mean"] == pytest.approx(2 / 3)  # the near start left out
    assert res["rows"]["b"]["sr_far"]["vs_reference"]["over_episodes"][0] == pytest.approx(1 / 3)
    text = runner.table(exp, res)
    assert "| b | learned | 75.0 ± 0.0 | 66.7 ± 0.0 | 1.500 ± 0.000 |" in text
