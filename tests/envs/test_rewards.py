"""The papers' rewards."""

from __future__ import annotations

import pytest

from kgnav.envs import AZHPHighLevelReward, GraphNavEnv, HSPNavReward, make
from kgnav.envs.rewards import HSPNavRewardConfig, azhp_high_level, azhp_low_level, hspnav_reward, sfodnav_reward
from kgnav.envs.teacher import shortest_path_action


def test_azhp_low_level() -> None:
    assert azhp_low_level(6.0, 4.5, stopped=False, success=False) == 1.5
    assert azhp_low_level(4.5, 6.0, stopped=False, success=False) == -1.5
    assert azhp_low_level(2.0, 2.0, stopped=True, success=True) == 10.0
    assert azhp_low_level(9.0, 9.0, stopped=True, success=False) == -10.0
    assert azhp_low_level(0.0, 2.0, stopped=False, success=False, passed_goal=True) == -12.0


def test_azhp_high_level_sums_the_interval() -> None:
    assert azhp_high_level([1.0, -0.5, 10.0]) == 10.5
    env = AZHPHighLevelReward(make("house", seed=0, episodes=2))
    env.reset(seed=0, options={"episode": 0})
    base = env.unwrapped
    assert isinstance(base, GraphNavEnv)
    rewards = []
    for _ in range(3):
        _, r, *_ = env.step(shortest_path_action(base))
        rewards.append(float(r))
    assert env.end_subgoal() == pytest.approx(sum(rewards))
    assert env.end_subgoal() == 0.0


def test_passing_the_goal_is_penalised(house_env: GraphNavEnv) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 0})
    while not env.at_goal(env.state.node):  # type: ignore[union-attr]
        env.step(shortest_path_action(env))
    s = env.state
    assert s is not None
    away = int(s.scene.graph.neighbor_indices(s.node)[0])
    _, reward, _, _, info = env.step(away)
    assert info["passed_goal"]  # it left a goal viewpoint without stopping
    assert reward == pytest.approx(-(info["distance"] - info["previous_distance"]) - 10.0)


def test_hspnav_reward() -> None:
    c = HSPNavRewardConfig()
    assert (c.time_penalty, c.collision_penalty, c.collision_step, c.success_reward, c.success_distance) == (
        -0.01,
        -0.25,
        0.125,
        10.0,
        1.0,
    )
    assert hspnav_reward(0.5, 3.0, 2.5, stopped=False) == pytest.approx(-0.01 + 0.5)
    assert hspnav_reward(0.1, 3.0, 3.0, stopped=False) == pytest.approx(-0.26)
    assert hspnav_reward(0.5, 1.2, 0.9, stopped=True) == pytest.approx(-0.01 + 0.3 + 10.0)
    assert hspnav_reward(0.5, 1.6, 1.1, stopped=True) == pytest.approx(-0.01 + 0.5)
    env = HSPNavReward(make("house", seed=0, episodes=2))
    obs, _ = env.reset(seed=0, options={"episode": 0})
    _, r, *_, _info = env.step(int(obs["node"]))  # an invalid move: no motion, a collision
    assert r == pytest.approx(-0.26)


def test_sfodnav_reward() -> None:
    assert sfodnav_reward(False) == -0.04 and sfodnav_reward(True) == 1.0
