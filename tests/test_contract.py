"""The agent contract across every registered component: each planner on each env, bare and wrapped.

A planner either runs episodes through the runner that ``kgnav run`` uses (records and predictions come
from the final ``info["episode"]``) or says at reset, with a typed error, what it needs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from kgnav.contract import EpisodeRecord, TaskSpec
from kgnav.envs import make
from kgnav.envs.wrappers import wrap
from kgnav.errors import ConfigError, EmptyRun, IncompatibleAgent
from kgnav.eval.runner import RunSpec, run
from kgnav.metrics import episode_metrics
from kgnav.paths import data_root
from kgnav.registry import get, names

WRAPPERS = [(), *[(w,) for w in names("wrapper")]]
SMALL_ENVS: dict[str, dict[str, Any]] = {
    "house": {"seed": 2, "episodes": 3, "per_house": 3},
    "asknav": {"seed": 2, "episodes": 3, "per_house": 3},
    "grid": {"episodes": 3, "max_steps": 200},
    "r2r": {"split": "val_seen"},
    "reverie": {"split": "val_seen"},
    "objectnav": {"seed": 2, "episodes": 3, "per_house": 3, "max_steps": 60},
}
GRAPH_ONLY = {"frontier", "knowledge"}  # non-learned planners that read graph observations (grid has none)
LEARNED = {s.planner: s for s in (get("system", n) for n in names("system")) if s.planner}
"""Each learned system's planner: its tiny run, and the envs it runs on (kgnav.systems.System.runs_on)."""


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str | None]:
    """Each learned system's tiny run, built on first use."""

    class Lazy(dict[str, str | None]):
        def __missing__(self, planner: str) -> str | None:
            tiny_run = LEARNED[planner].tiny_run
            assert tiny_run is not None, f"system {LEARNED[planner].name} has no tiny_run for the contract test"
            self[planner] = tiny_run(tmp_path_factory.mktemp(planner))
            return self[planner]

    return Lazy()


@pytest.fixture(scope="module")
def hspnav_checkpoint(checkpoints: dict[str, str | None]) -> str:
    path = checkpoints["hspnav"]
    assert path is not None
    return path


@pytest.mark.parametrize("wrappers", WRAPPERS, ids=lambda w: "+".join(w) or "bare")
@pytest.mark.parametrize("env", sorted(SMALL_ENVS))
@pytest.mark.parametrize("planner", names("planner"))
def test_every_planner_on_every_env(
    planner: str, env: str, wrappers: tuple[str, ...], checkpoints: dict[str, str | None]
) -> None:
    """Generated from the registry: every planner (a learned one from its system's tiny run) on every env."""
    if env in ("r2r", "reverie") and not (data_root() / "mp3d_connectivity").is_dir():
        pytest.skip(f"real scans not found under {data_root()}; set KGNAV_DATA")
    options = dict(SMALL_ENVS[env])
    kwargs: dict[str, Any] = {}
    if planner in LEARNED:
        checkpoint = checkpoints[planner]
        if checkpoint is None:
            pytest.skip(f"the data a {planner} model is built from is not under {data_root()}")
        kwargs = {"checkpoint": checkpoint}
        options |= LEARNED[planner].runs_on.get(env, {})
    spec = RunSpec(env, planner, options, kwargs, seed=0, wrappers=wrappers)
    if env in ("grid", "objectnav") and "assistant" in wrappers:
        with pytest.raises(ConfigError, match="graph navigation"):  # the assistant's rules read a graph
            run(spec, episodes=2)
        return
    if planner in LEARNED and env not in LEARNED[planner].runs_on:
        with pytest.raises(IncompatibleAgent) as err:  # its task's kind, layout or observations are not these
            run(spec, episodes=2)
        assert err.value.agent == planner and str(err.value)
        return
    if env == "grid" and planner in GRAPH_ONLY:
        with pytest.raises(IncompatibleAgent, match="graph observations") as err:
            run(spec, episodes=2)
        assert err.value.agent == planner and err.value.missing
        return
    result = run(spec, episodes=2)
    assert len(result.records) == len(result.predictions) == 2
    assert 0.0 <= result.summary["sr"] <= 1.0 and result.summary["steps"] >= 1
    if planner == "oracle" and env != "objectnav":  # the continuous env's geodesic teacher: ~92 %, tested apart
        assert result.summary["sr"] == 1.0


def test_hspnav_runs_in_the_subgoal_layout(hspnav_checkpoint: str) -> None:
    env = {**SMALL_ENVS["objectnav"], "actions": "subgoal", "local_map": 32, "max_steps": 8}
    result = run(RunSpec("objectnav", "hspnav", env, {"checkpoint": hspnav_checkpoint}, seed=0), episodes=2)
    assert len(result.records) == 2 and result.summary["steps"] >= 1


def test_hspnav_asks_its_network_again_only_for_a_new_input(hspnav_checkpoint: str) -> None:
    from kgnav.systems.hspnav.agent import HSPNavPlanner

    env = make("objectnav", **{**SMALL_ENVS["objectnav"], "actions": "subgoal", "local_map": 32, "max_steps": 8})
    planner = HSPNavPlanner(hspnav_checkpoint)
    calls = []
    forward = planner.net.forward
    planner.net.forward = lambda *a, **k: calls.append(1) or forward(*a, **k)  # type: ignore[method-assign]
    obs, info = env.reset(seed=0, options={"episode": 0})
    planner.reset(info["task"], obs, info, seed=0)
    first = planner.act(obs, info)
    q = planner.q.copy()
    assert planner.act(obs, info) == first and len(calls) == 1 and np.array_equal(planner.q, q)  # the same input
    moved = planner.act(env.step(first)[0], info)  # a new frame, map and pose: asked again
    assert len(calls) == 2 and moved in range(int(env.action_space.n))


@pytest.mark.parametrize("env", ["house", "asknav", "grid"])
def test_info_carries_the_task_and_the_final_record(env: str) -> None:
    wrapped = wrap(make(env, **SMALL_ENVS[env]), ["teacher"])
    _, info = wrapped.reset(seed=0, options={"episode": 1})
    task = info["task"]
    assert isinstance(task, TaskSpec) and task.kind == env and task.num_actions == wrapped.action_space.n
    assert task.graph == (env != "grid") and task.max_steps >= 1
    done, steps = False, 0
    while not done:
        _, _, terminated, truncated, info = wrapped.step(info["teacher"].shortest)
        done, steps = terminated or truncated, steps + 1
    record = info["episode"]
    assert isinstance(record, EpisodeRecord) and record.steps == steps and record.kind == env
    assert episode_metrics(record)["sr"] == 1.0  # the teacher's shortest path succeeds
    assert "teacher" not in info  # no signal after the end


def test_the_assistant_wraps_any_planner_the_contract_allows() -> None:
    """The assistant used to break every planner that read ``env.tasks`` through the wrapper."""
    from kgnav.envs import AskForHelp
    from kgnav.planners import make_planner

    env = AskForHelp(make("house", **SMALL_ENVS["house"]))
    for name in ("random", "frontier", "knowledge"):
        planner = make_planner(name)
        obs, info = env.reset(seed=0, options={"episode": 0})
        planner.reset(info["task"], obs, info, seed=0)
        assert planner.act(obs, info) in range(int(env.action_space.n))


def test_the_oracle_without_the_teacher_says_what_it_needs() -> None:
    from kgnav.planners import make_planner

    env = make("house", **SMALL_ENVS["house"])
    obs, info = env.reset(seed=0, options={"episode": 0})
    with pytest.raises(IncompatibleAgent, match="teacher"):
        make_planner("oracle").reset(info["task"], obs, info, seed=0)


def test_a_run_without_episodes_is_an_error() -> None:
    with pytest.raises(EmptyRun, match="no episode"):
        run(RunSpec("grid", "random", SMALL_ENVS["grid"]), episodes=[])


def test_unknown_wrapper_lists_the_valid_ones() -> None:
    from kgnav.errors import UnknownComponent

    with pytest.raises(UnknownComponent, match="assistant"):
        run(RunSpec("house", "random", SMALL_ENVS["house"], wrappers=("nope",)), episodes=1)


def test_cli_runs_grid_with_random(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from kgnav.cli import main

    out = tmp_path / "grid.json"
    assert main(["run", "--env", "grid", "--planner", "random", "--episodes", "5", "--out", str(out), "--quiet"]) == 0
    assert "5 episodes" in capsys.readouterr().out and out.is_file()


def test_cli_applies_repeated_wrappers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from kgnav.cli import main

    out = tmp_path / "house.json"
    argv = [
        "run",
        "--env",
        "house",
        "--planner",
        "frontier",
        "--episodes",
        "3",
        "--wrapper",
        "teacher",
        "--wrapper",
        "assistant",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    assert "3 episodes" in capsys.readouterr().out


def test_runs_with_the_assistant_record_its_requests_per_rule() -> None:
    """The runner hands the agent's distribution to the ask rules and records asks per episode and rule."""
    spec = RunSpec("asknav", "random", {"seed": 0, "episodes": 4, "actions": "local"}, wrappers=("assistant",))
    result = run(spec, episodes=4, quiet=True)
    rows = result.records
    assert {"asks", "ask_uncertain", "ask_deviate", "ask_unmoved", "ask_arrive", "ask_why_not"} <= set(rows.columns)
    assert (rows["asks"] <= 10).all() and (rows["ask_uncertain"] > 0).all()  # a random agent is confused
    parts = rows[[f"ask_{r}" for r in ("arrive", "deviate", "uncertain", "unmoved", "why_not")]].sum(axis=1)
    assert (parts == rows["asks"]).all() and (rows["ask_why_not"] == 0).all()  # AKCR-AH's rules: no "why_not"
