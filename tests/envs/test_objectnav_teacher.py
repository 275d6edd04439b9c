"""The subgoal layout's teacher: every pixel's oracle value, and a teacher that reaches the goal."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from kgnav.envs.objectnav import make_objectnav
from kgnav.envs.objectnav_teacher import ORACLE_GAMMA, oracle_return, subgoal_values
from kgnav.envs.wrappers import wrap
from kgnav.errors import ConfigError


def test_each_pixels_value_is_the_reward_the_env_pays_for_it_plus_the_discounted_oracle_return() -> None:
    env = make_objectnav(seed=3, episodes=4, per_house=2, actions="subgoal", local_map=16)
    rng = np.random.default_rng(0)
    checked = blocked = 0
    for episode in range(4):
        env.reset(seed=episode, options={"episode": episode})
        for _ in range(6):
            values = subgoal_values(env)
            for action in rng.choice(np.delete(np.arange(256), env.stop_action), 12, replace=False):
                probe = copy.deepcopy(env)
                _, reward, _, _, info = probe.step(int(action))
                expected = reward + ORACLE_GAMMA * float(oracle_return(np.array(info["distance"]), env)[()])
                assert math.isclose(float(values[action]), expected, rel_tol=1e-5, abs_tol=1e-5)
                checked += 1
                blocked += info["moved"] < 0.125
            env.step(int(rng.choice(np.delete(np.arange(256), env.stop_action))))
    assert checked == 288 and 0 < blocked < checked  # walls were met: the collision branch is checked too


def test_the_oracle_return_counts_steps_of_a_quarter_metre_then_the_successful_stop() -> None:
    env = make_objectnav(seed=0, episodes=1, actions="subgoal", local_map=16)
    g = ORACLE_GAMMA
    v = oracle_return(np.array([0.0, 0.25, 0.6]), env)
    assert math.isclose(v[0], 9.99)
    assert math.isclose(v[1], 0.24 + g * 9.99)
    assert math.isclose(v[2], (0.2 - 0.01) * (1 + g + g * g) + g**3 * 9.99)  # 3 steps of 0.2 m


def test_the_teacher_reaches_the_goal_in_the_subgoal_layout_near_the_shortest_path() -> None:
    env = wrap(make_objectnav(seed=900, episodes=6, actions="subgoal", local_map=32), ["teacher"])
    for episode in range(6):
        _, info = env.reset(seed=episode, options={"episode": episode})
        assert info["teacher"].values.shape == (32 * 32,) and info["teacher"].stop == env.unwrapped.stop_action
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(info["teacher"].action)
            done = terminated or truncated
        record = info["episode"]
        assert info["success"], episode
        assert sum(record.hop_lengths) <= 1.2 * record.shortest + 1.0


def test_the_discrete_layout_has_no_values_and_values_need_an_episode() -> None:
    env = wrap(make_objectnav(seed=0, episodes=1), ["teacher"])
    _, info = env.reset(seed=0, options={"episode": 0})
    assert info["teacher"].values is None and info["teacher"].stop == 0
    with pytest.raises(ConfigError, match="subgoal layout"):
        subgoal_values(env.unwrapped)
    with pytest.raises(ConfigError, match="reset"):
        subgoal_values(make_objectnav(seed=0, episodes=1, actions="subgoal", local_map=16))
