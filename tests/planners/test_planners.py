"""Planners: every registered one runs; the oracle is perfect; knowledge beats frontier beats random on houses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.eval.runner import RunSpec, run
from kgnav.planners import InstructionParser, make_planner
from kgnav.registry import names

HOUSES = {"seed": 3, "episodes": 60, "per_house": 6}


@pytest.fixture(scope="module")
def results() -> dict[str, dict[str, float]]:
    learned = {"azhp", "sfodnav", "akcr", "hspnav"}  # these need a checkpoint (tests/test_contract.py runs them)
    return {p: run(RunSpec("house", p, HOUSES, seed=3)).summary for p in names("planner") if p not in learned}


def test_every_planner_runs(results: dict[str, dict[str, float]]) -> None:
    assert set(results) == {"random", "stop", "oracle", "frontier", "knowledge"}
    for summary in results.values():
        assert 0.0 <= summary["sr"] <= 1.0 and summary["steps"] >= 1


def test_the_stop_row_ends_every_episode_where_it_began(results: dict[str, dict[str, float]]) -> None:
    assert results["stop"]["steps"] == 1.0 and results["stop"]["sr"] < results["random"]["sr"]


@pytest.mark.parametrize("env", ["grid", "objectnav", "asknav"])
def test_always_stop_is_one_step_on_every_task(env: str) -> None:
    result = run(RunSpec(env, "stop", {"episodes": 4}, seed=0), episodes=4)
    assert result.summary["steps"] == 1.0 and 0.0 <= result.summary["sr"] < 1.0


def test_oracle_is_perfect(results: dict[str, dict[str, float]]) -> None:
    assert results["oracle"]["sr"] == results["oracle"]["rgs"] == 1.0
    assert results["oracle"]["spl"] == pytest.approx(1.0)


def test_ranking_on_houses(results: dict[str, dict[str, float]]) -> None:
    assert results["knowledge"]["sr"] > results["frontier"]["sr"] > results["random"]["sr"]


def test_knowledge_beats_frontier_on_asknav() -> None:
    spec = {"seed": 1, "episodes": 60, "per_house": 6}
    k = run(RunSpec("asknav", "knowledge", spec, seed=1)).summary
    f = run(RunSpec("asknav", "frontier", spec, seed=1)).summary
    assert k["sr"] > f["sr"] and k["rsr"] > f["rsr"]


def test_instruction_parser_takes_the_last_object() -> None:
    parser = InstructionParser(["pillow", "bed", "white board", "board", "bedroom"], rooms=["bedroom"])
    targets, rooms = parser.parse("Go to the bedroom and bring me the pillow on the bed.")
    assert targets[0] == 1 and 0 in targets and rooms == ["bedroom"]
    targets, _ = parser.parse("Clean the white board")
    assert targets[0] == 2  # the longer label wins over its part
    assert parser.parse("Find the pillows")[0] == [0]


def test_random_planner_is_seeded() -> None:
    from kgnav.envs import make

    env = make("house", seed=0, episodes=3)
    actions = []
    for _ in range(2):
        planner = make_planner("random")
        obs, info = env.reset(seed=1, options={"episode": 0})
        planner.reset(info["task"], obs, info, seed=9)
        actions.append([planner.act(obs, info) for _ in range(5)])
    assert actions[0] == actions[1]


@pytest.mark.parametrize("planner", ["random", "frontier", "knowledge", "oracle"])
def test_every_planner_runs_on_r2r(planner: str, mp3d_dir: object, vln_dir: object) -> None:
    """R2R has no object labels: label-reading planners fall back to exploration."""
    summary = run(RunSpec("r2r", planner, {"split": "val_seen"}, seed=0), episodes=8).summary
    assert summary["steps"] >= 1
    assert summary["sr"] == 1.0 if planner == "oracle" else 0.0 <= summary["sr"] <= 1.0


@settings(max_examples=60, deadline=None)
@given(
    points=st.lists(st.tuples(*[st.integers(-8, 8)] * 3), min_size=2, max_size=30),
    scale=st.sampled_from([0.5, 1.5, 0.1]),
)
def test_nearest_agrees_on_both_paths(points: list[tuple[int, int, int]], scale: float) -> None:
    """Few candidates are compared in Python, many with numpy: the same node, ties to the first listed."""
    from kgnav.planners.base import ExploredMap

    m = ExploredMap(len(points), 1, labels=False)
    xyz = np.asarray(points, np.float32) * np.float32(scale)  # lattice points: many exact ties
    m.pos[:] = xyz
    m.xyz = dict(enumerate(xyz.tolist()))
    cands = np.arange(1, len(points))
    d2 = ((xyz[cands].astype(np.float64) - xyz[0]) ** 2).sum(axis=1)
    expected = int(cands[np.flatnonzero(d2 == d2.min())[0]])
    assert m.nearest(0, cands) == m.nearest(0, cands.tolist()) == expected
