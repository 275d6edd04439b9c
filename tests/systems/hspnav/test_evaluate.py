"""HSPNav's Tables I-II: the held-out test set, the baselines on it, the random sub-goal policy, the tables."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kgnav.envs.objectnav import GOALS, make_objectnav
from kgnav.envs.objectnav_tasks import goal_mix
from kgnav.errors import ConfigError
from kgnav.planners import make_planner
from kgnav.systems.hspnav.evaluate import (
    TEST_SEED,
    VALIDATION_SEED,
    evaluate_method,
    heldout_spec,
    results_tables,
    summarise,
    write_records,
)
from kgnav.systems.hspnav.learner import HSPNavRun, train_hspnav
from kgnav.systems.hspnav.model import HSPNavConfig


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("hspnav") / "run"
    run = HSPNavRun(
        model=HSPNavConfig(map_size=32, dim=16),
        envs=2,
        episodes=4,
        warmup=4,
        batch=4,
        replay=20,
        max_steps=6,
        category_houses=3,
        gt_semantics=True,
    )
    train_hspnav(run, out, iterations=4, quiet=True)
    return out


def test_every_method_meets_the_same_held_out_episodes_with_the_papers_goal_mix(tiny_run: Path) -> None:
    frontier = evaluate_method("frontier", 3, max_steps=15, quiet=True)
    random = evaluate_method("random", 3, checkpoint=tiny_run, map_size=32, max_steps=15, quiet=True)
    assert [r["goal"] for r in frontier] == [r["goal"] for r in random] == goal_mix(3, seed=TEST_SEED)
    assert [r["instr_id"] for r in frontier] == [r["instr_id"] for r in random]
    assert all(r["instr_id"].startswith(f"objnav{TEST_SEED}-") for r in frontier)  # houses no training seed draws
    assert all(0.0 <= r["spl"] <= r["sr"] <= 1.0 and r["steps"] <= 15 for r in frontier + random)
    assert heldout_spec("full", 5, gt=True, checkpoint=tiny_run).env_kwargs["noise"] is None
    assert heldout_spec("frontier", 5).env_kwargs["noise"] is not None  # Table I: the segmentation noise
    val = evaluate_method("frontier", 3, max_steps=15, quiet=True, split="val")
    assert all(r["instr_id"].startswith(f"objnav{VALIDATION_SEED}-") for r in val)  # neither test nor training
    assert len({TEST_SEED, VALIDATION_SEED, 0, 1, 2}) == 5
    assert heldout_spec("full", 5, checkpoint=tiny_run, recover=True).planner_kwargs["recover"] is True
    assert "recover" not in heldout_spec("random", 5, checkpoint=tiny_run, recover=True).planner_kwargs
    with pytest.raises(ConfigError, match="split"):
        heldout_spec("frontier", 5, split="dev")
    with pytest.raises(ConfigError, match="method"):
        heldout_spec("sscnav", 5)
    with pytest.raises(ConfigError, match="checkpoint"):
        heldout_spec("full", 5)


def test_a_test_set_split_into_parts_gives_the_records_of_a_whole_run(tiny_run: Path) -> None:
    whole = evaluate_method("random", 4, checkpoint=tiny_run, map_size=32, max_steps=12, quiet=True)
    parts = [
        r
        for part in ([2, 3], [0, 1])
        for r in evaluate_method("random", 4, checkpoint=tiny_run, map_size=32, max_steps=12, quiet=True, indices=part)
    ]
    assert [r["episode"] for r in parts] == [2, 3, 0, 1]
    assert sorted(parts, key=lambda r: r["episode"]) == whole  # same starts, goals, noise and draws
    with pytest.raises(ConfigError, match="indices.*0 .. 3"):
        evaluate_method("frontier", 4, max_steps=12, quiet=True, indices=[3, 4])


def test_random_subgoals_never_pick_the_centre_and_stop_on_the_stop_check(tiny_run: Path) -> None:
    env = make_objectnav(seed=2, episodes=2, actions="subgoal", local_map=32, max_steps=40)
    obs, info = env.reset(seed=0, options={"episode": 0})
    planner = make_planner("hspnav", checkpoint=str(tiny_run), policy="random")
    planner.reset(info["task"], obs, info, seed=3)
    assert not planner.perception.gsp  # the random policy reads no graph
    actions = [planner.act(obs, info) for _ in range(300)]
    assert env.stop_action not in actions and len(set(actions)) > 200
    near = dict(obs)
    near["depth"] = np.full_like(obs["depth"], 1.0)
    goal = planner.categories.names.index(GOALS[int(obs["goal"])])
    vocab = info["task"].vocabulary.labels
    label = next(i for i in range(2, len(vocab)) if planner.perception.lookup[i] == goal)
    near["semantic_top3"] = np.full_like(obs["semantic_top3"], label)
    near["semantic_conf"] = np.ones_like(obs["semantic_conf"])
    assert planner.act(near, info) == env.stop_action
    with pytest.raises(ConfigError, match="policy"):
        make_planner("hspnav", checkpoint=str(tiny_run), policy="softmax")


def test_the_tables_average_seeds_and_split_by_category(tmp_path: Path) -> None:
    def records(srs: list[float], goals: list[str]) -> list[dict[str, object]]:
        return [{"goal": g, "sr": s, "spl": 0.5 * s} for s, g in zip(srs, goals, strict=True)]

    goals = ["table", "table", "sink", "bed"]
    write_records(tmp_path / "results" / "full_s0.json", "full", records([1, 0, 1, 0], goals))
    write_records(tmp_path / "results" / "full_s1.json", "full", records([1, 1, 1, 1], goals))
    write_records(tmp_path / "results" / "frontier_s0.json", "frontier", records([0, 0, 1, 0], goals))
    write_records(tmp_path / "results" / "full_gt_s0.json", "full", records([1, 1, 0, 0], goals))
    s = summarise(records([1, 0, 1, 0], goals))
    assert s["all"]["sr"] == 50.0 and s["table"]["sr"] == 50.0 and s["sink"]["spl"] == 0.5 and "toilet" not in s
    text = results_tables(tmp_path)
    full = next(line for line in text.splitlines() if line.startswith("full "))
    assert "75.0 ± 35.4" in full and full.split()[1] == "2"  # two seeds: mean ± sample sd
    assert any(line.startswith("frontier") and "25.0" in line for line in text.splitlines())
    assert next(line for line in text.splitlines() if line.startswith("full ")).split()[-4:] == ["-"] * 4
    diag = [
        {"goal": "sink", "sr": 1.0, "spl": 0.5, "ne": 0.5, "tl": 4.0, "osr": 1.0, "steps": 12.0},
        {"goal": "bed", "sr": 0.0, "spl": 0.0, "ne": None, "tl": 8.0, "osr": 1.0, "steps": 500.0},
    ]
    write_records(tmp_path / "results" / "knowledge_s0.json", "knowledge", diag)
    knowledge = next(line for line in results_tables(tmp_path).splitlines() if line.startswith("knowledge"))
    assert knowledge.split()[-4:] == ["0.5", "6.0", "100.0", "50.0"]  # NE of the finite ones, TL, OSR, ended
    table_1, table_2 = text.split("Table II")
    gt = next(line for line in table_2.splitlines() if line.startswith("full +GT"))
    assert "100.0/50.0" in gt and gt.split()[-1] == "50.0/25.0"  # table column, then all
    gt_row = next(line for line in table_1.splitlines() if line.startswith("full +GT"))  # true labels in Table I too
    assert gt_row.split()[2:4] == ["1", "50.0"] and not any(
        line.startswith("no-gsp +GT") for line in table_1.splitlines()
    )
    assert json.loads((tmp_path / "results" / "full_s0.json").read_text())["method"] == "full"
    with pytest.raises(ConfigError, match="results"):
        results_tables(tmp_path / "empty")


def test_paired_tests_count_the_episodes_only_one_result_solves(tmp_path: Path) -> None:
    from kgnav.systems.hspnav.evaluate import mcnemar_exact, paired_tests

    def records(srs: list[int], steps: list[int]) -> list[dict[str, object]]:
        return [
            {"episode": e, "goal": "bed", "sr": float(s), "spl": 0.0, "steps": float(n)}
            for e, (s, n) in enumerate(zip(srs, steps, strict=True))
        ]

    results = tmp_path / "results"
    write_records(results / "full_s0.json", "full", records([1, 1, 1, 1, 1, 1, 0, 1], [9, 9, 9, 9, 9, 9, 9, 500]))
    write_records(results / "no-gsp_s0.json", "no-gsp", records([0, 0, 0, 0, 0, 0, 0, 1], [500] * 7 + [20]))
    write_records(results / "full_gt_s0.json", "full", records([1, 1, 1, 1, 1, 1, 1, 0], [9] * 8))
    write_records(results / "frontier_s0.json", "frontier", records([1] * 8, [9] * 8))
    lines = paired_tests(tmp_path).splitlines()
    row = next(line for line in lines if line.split()[:3] == ["full_s0", "vs", "no-gsp_s0"])
    assert row.split()[3:] == ["6", "/", "0", "p", "=", "0.031"]  # 6 only full solves, none only -GSP: 2 / 2^6
    gt = next(line for line in lines if line.split()[:3] == ["full_gt_s0", "vs", "full_s0"])
    assert gt.split()[3:6] == ["1", "/", "1"] and gt.endswith("p = 1.000")
    stops = {
        line.split()[0]: line.split()[1:]
        for line in lines[lines.index(next(x for x in lines if x.startswith("Stops"))) + 1 :]
    }
    assert stops["full_s0"] == ["6", "/", "7"] and stops["no-gsp_s0"] == ["1", "/", "1"] and "frontier_s0" not in stops
    assert mcnemar_exact(24, 5) < 0.001 < mcnemar_exact(24, 6) and mcnemar_exact(3, 3) == 1.0


def test_the_evaluator_hands_recover_to_the_agent(tiny_run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from kgnav.systems.hspnav.agent import HSPNavPlanner

    seen: list[bool] = []
    act = HSPNavPlanner.act

    def spy(self: HSPNavPlanner, obs: dict[str, object], info: dict[str, object]) -> int:
        seen.append(self.recover)
        return act(self, obs, info)

    monkeypatch.setattr(HSPNavPlanner, "act", spy)
    for recover in (False, True):
        seen.clear()
        evaluate_method("full", 2, checkpoint=tiny_run, map_size=32, max_steps=4, quiet=True, recover=recover)
        assert seen and set(seen) == {recover}


def test_records_are_written_whole_and_replace_the_old_file(tmp_path: Path) -> None:
    """A reader sharing an evaluation never meets half a file: the records go to a temporary file that is
    renamed over the target, and nothing else is left in the folder."""
    target = tmp_path / "parts" / "full_s0" / "0000-0025.json"
    write_records(target, "full", [{"goal": "sink", "sr": 1.0, "ne": float("nan")}], seconds=1.5)
    write_records(target, "full", [{"goal": "bed", "sr": 0.0}], seconds=2.0)
    saved = json.loads(target.read_text())
    assert saved["records"] == [{"goal": "bed", "sr": 0.0}] and saved["seconds"] == 2.0
    assert [p.name for p in target.parent.iterdir()] == ["0000-0025.json"]


def test_lock_step_episodes_get_the_trajectories_of_single_ones(tiny_run: Path) -> None:
    """``kgnav run --lockstep 3``: three episodes decided by one forward a step, as if run one by one."""
    from kgnav.eval.runner import RunSpec, run

    env = {"seed": 2, "episodes": 5, "per_house": 5, "actions": "subgoal", "local_map": 32, "max_steps": 12}
    for recover in (False, True):
        one = run(RunSpec("objectnav", "hspnav", env, {"checkpoint": str(tiny_run), "recover": recover}, seed=4))
        many = run(
            RunSpec("objectnav", "hspnav", env, {"checkpoint": str(tiny_run), "recover": recover}, seed=4, lockstep=3)
        )
        assert one.predictions == many.predictions
        assert one.records["steps"].tolist() == many.records["steps"].tolist()
