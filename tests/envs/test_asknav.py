"""ASKNAV on houses: the local action layout and its teacher, the splits, the vocabulary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from kgnav.envs import GraphNavEnv, make
from kgnav.envs.tasks import ASKNAV_SPLITS
from kgnav.envs.teacher import shortest_path_action
from kgnav.errors import ConfigError


def _local(**kw: object) -> GraphNavEnv:
    env = make("asknav", actions="local", **kw)
    assert isinstance(env, GraphNavEnv)
    return env


def test_local_layout_passes_gymnasiums_checks() -> None:
    env = _local(episodes=6)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0, options={"episode": 0})
    task = info["task"]
    d = task.max_degree
    assert env.action_space.n == d + 2 and task.num_actions == d + 2  # type: ignore[attr-defined]
    assert (task.neighbour_actions, task.stop_action, task.node_actions, task.object_stop) == (d, d + 1, 0, False)
    mask = obs["action_mask"]
    assert (mask[:d] == (obs["neighbours"] >= 0)).all() and mask[d] == 1 and mask[d + 1] == 1


def test_local_moves_stay_and_stop() -> None:
    env = _local(episodes=3)
    obs, _ = env.reset(seed=0, options={"episode": 0})
    here = int(obs["node"])
    obs, _, _, _, info = env.step(env.stay_action)
    assert int(obs["node"]) == here and not info["invalid"] and obs["step"] == 1
    slot = int(np.flatnonzero(obs["neighbours"] >= 0)[-1])
    target = int(obs["neighbours"][slot])
    obs, _, _, _, info = env.step(slot)
    assert int(obs["node"]) == target and not info["invalid"] and info["hops"] == 1
    empty = int(np.flatnonzero(obs["neighbours"] < 0)[0])
    obs, _, _, _, info = env.step(empty)  # an empty slot changes nothing
    assert int(obs["node"]) == target and info["invalid"]
    _, _, terminated, _, info = env.step(env.stop_action)
    assert terminated and info["stopped"]


def test_the_local_teacher_succeeds_within_the_step_limit() -> None:
    env = _local(episodes=500)
    wins = 0
    for i in range(500):
        env.reset(seed=i, options={"episode": i})
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(shortest_path_action(env))
            done = terminated or truncated
        wins += bool(info["success"] and terminated)
    assert wins >= 495  # >= 99 %


def test_splits_keep_houses_apart(knowledge_data_dir: Path) -> None:
    train = make("asknav", split="train", episodes=None)
    seen = make("asknav", split="val_seen", episodes=None)
    unseen = make("asknav", split="val_unseen", episodes=None)
    assert (len(train.tasks), len(seen.tasks), len(unseen.tasks)) == (12000, 1000, 1000)  # type: ignore[attr-defined]
    assert ASKNAV_SPLITS["train"] == (600, 20)

    def houses(env: object, count: int) -> set[str]:
        return {env.tasks.get(i)[0].scan for i in range(0, count, env.tasks.per_house)}  # type: ignore[attr-defined]

    train_houses = {f"house0-{h}" for h in range(600)}
    seen_houses, unseen_houses = houses(seen, 1000), houses(unseen, 1000)
    assert seen_houses <= train_houses and len(seen_houses) == 500
    assert not unseen_houses & train_houses and len(unseen_houses) == 100
    # a seen house is the training house itself; its episodes are new draws
    a, b = train.tasks.get(0)[0], seen.tasks.get(0)[0]  # type: ignore[attr-defined]
    assert a.scan == b.scan and np.array_equal(a.graph.pos, b.graph.pos)
    train_eps = {(t.episode.start, t.episode.instruction) for t in (train.tasks.get(i)[1] for i in range(40))}  # type: ignore[attr-defined]
    seen_eps = [(t.episode.start, t.episode.instruction) for t in (seen.tasks.get(i)[1] for i in range(4))]  # type: ignore[attr-defined]
    assert sum(e in train_eps for e in seen_eps) <= 1
    with pytest.raises(ConfigError, match="val_seen reuses"):
        make("asknav", split="val_seen", episodes=2000, per_house=1)
    with pytest.raises(ConfigError, match="split"):
        make("asknav", split="test")


def test_asknav_places_most_of_its_vocabulary(knowledge_data_dir: Path) -> None:
    env = make("asknav", episodes=4)
    placement = env.tasks.placement  # type: ignore[attr-defined]
    assert placement is not None and len(env.tasks.labels) >= 200  # type: ignore[attr-defined]
    assert len(placement.labels) + len(placement.left_out) == 289


def _walk(env: GraphNavEnv, episode: int) -> tuple[list[int], dict[str, object], bool]:
    """A frontier planner's episode in the global layout: the trajectory, the last info, whether it stopped."""
    from kgnav.planners import make_planner

    planner = make_planner("frontier")
    obs, info = env.reset(seed=episode, options={"episode": episode})
    planner.reset(info["task"], obs, info, seed=episode)
    while True:
        obs, _, terminated, truncated, info = env.step(planner.act(obs, info))
        if terminated or truncated:
            assert env.state is not None
            return list(env.state.trajectory), info, bool(terminated)


def test_a_walking_budget_cuts_global_moves_where_the_local_layout_would_stop() -> None:
    free = make("asknav", episodes=60)
    budget = make("asknav", episodes=60, max_hops=6)
    assert isinstance(free, GraphNavEnv) and isinstance(budget, GraphNavEnv)
    cut = 0
    for i in range(60):
        whole, end, stopped = _walk(free, i)
        walked, info, stopped_b = _walk(budget, i)
        if len(whole) - 1 < 6:  # within the budget nothing changes, the stop included
            assert walked == whole and stopped_b == stopped and info["success"] == end["success"]
            continue
        # past it: the same walk up to the budget, then the episode ends without a stop
        cut += 1
        assert walked == whole[:7] and not stopped_b and info["hops"] == 6
    assert cut >= 10  # the budget bit in enough episodes to mean something
    with pytest.raises(ConfigError, match="max_hops"):
        make("asknav", episodes=2, max_hops=0)
