"""The teacher, the ask rules with their budget, and direct intervention."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs import AskForHelp, AskRules, Assistant, GraphNavEnv, make
from kgnav.envs.assistant import entropy
from kgnav.envs.teacher import r2r_teacher_action, shortest_path_action
from kgnav.errors import ConfigError

ONLY = {"deviate": None, "uncertain": None, "unmoved": None, "arrive": False, "why_not": False}


def _rules(**on: object) -> AskRules:
    return AskRules(**{**ONLY, **on})  # type: ignore[arg-type]


def test_r2r_teacher_minimises_detour(house_env: GraphNavEnv) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 4})
    s = env.state
    assert s is not None
    frontier = np.flatnonzero(s.frontier)
    cost = s.scene.graph.distances[s.node, frontier] + s.goal_distance[frontier]
    assert r2r_teacher_action(env) == frontier[np.argmin(cost)]
    done = False
    while not done:  # following it reaches the goal
        _, _, terminated, truncated, info = env.step(r2r_teacher_action(env))
        done = terminated or truncated
    assert info["success"] and terminated


def test_arrive_rule(house_env: GraphNavEnv) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 0})
    while not env.at_goal(env.state.node):  # type: ignore[union-attr]
        env.step(shortest_path_action(env))
    a = Assistant(_rules(arrive=True))
    assert a.reason(env, action=int(env.state.node)) == "arrive"  # type: ignore[union-attr]
    assert a.reason(env, action=env.stop_action) is None


def test_deviate_rule(house_env: GraphNavEnv) -> None:
    env = house_env
    _obs, _ = env.reset(seed=0, options={"episode": 1})
    a = Assistant(_rules(deviate=8.0))
    s = env.state
    assert s is not None
    path = [s.scene.graph.index_of[v] for v in s.task.episode.path]
    assert a.reason(env, 0) is None  # on the path
    far = int(np.argmax(s.scene.graph.distances[:, path].min(axis=1)))
    s.node = far  # put the agent far off the path
    assert s.scene.graph.distances[far, path].min() > 8.0
    assert a.reason(env, 0) == "deviate"


def test_uncertain_rule(house_env: GraphNavEnv) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 1})
    a = Assistant(_rules(uncertain=1.0))
    assert a.reason(env, 0, probs=[0.25, 0.25, 0.25, 0.25]) == "uncertain"  # gap 0 < 1
    assert a.reason(env, 0, probs=[0.97, 0.01, 0.01, 0.01]) is None  # gap ≈ 1.2 ≥ 1
    assert np.log(4) - entropy([0.97, 0.01, 0.01, 0.01]) > 1.0
    assert a.reason(env, 0, probs=None) is None


def test_unmoved_rule(house_env: GraphNavEnv) -> None:
    env = house_env
    obs, _ = env.reset(seed=0, options={"episode": 1})
    a = Assistant(_rules(unmoved=3))
    here = int(obs["node"])
    env.step(here)  # invalid: stays
    assert a.reason(env, 0) is None
    env.step(here)
    assert a.reason(env, 0) == "unmoved"


def test_why_not_rule_and_budget(house_env: GraphNavEnv) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 1})
    a = Assistant(_rules(why_not=True, budget=env.max_steps))
    assert a.reason(env, 0) == "why_not"
    small = Assistant(_rules(why_not=True, budget=2))
    assert small.reason(env, 0) is None  # 2 < 40 remaining steps
    for _ in range(env.max_steps - 2):
        env.step(int(env.state.node))  # type: ignore[union-attr]
    assert small.reason(env, 0) == "why_not"
    empty = Assistant(AskRules(budget=0))
    assert empty.reason(env, 0) is None
    with pytest.raises(ConfigError):
        AskRules(budget=-1)


def test_intervention_replaces_the_action_and_spends_budget() -> None:
    env = AskForHelp(make("house", seed=0, episodes=3), _rules(uncertain=1.0, budget=2))
    obs, info = env.reset(seed=0, options={"episode": 0})
    assert info["budget"] == 2
    base = env.unwrapped
    assert isinstance(base, GraphNavEnv)
    asked = []
    for _ in range(4):
        env.policy_probs = [0.5, 0.5]  # a confused agent
        expected = r2r_teacher_action(base)
        obs, _, terminated, truncated, info = env.step(int(obs["node"]))  # the agent would stay put
        asked.append(info["asked"])
        if info["asked"]:
            assert info["action"] == expected
        if terminated or truncated:
            break
    assert asked[:3] == ["uncertain", "uncertain", None] and info["budget"] == 0
