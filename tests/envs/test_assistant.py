"""The teacher, the ask rules with their budget, and direct intervention."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs import AskForHelp, AskRules, Assistant, GraphNavEnv, make
from kgnav.envs.assistant import PRESETS, entropy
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
    n = int(env.action_space.n)
    stop_most = np.full(n, 0.4 / (n - 1))
    stop_most[env.stop_action] = 0.6
    move_most = np.roll(stop_most, -1)  # the highest probability on another action
    # with a distribution, the rule reads its argmax, not the action the agent happened to sample
    assert a.reason(env, action=0, probs=stop_most) is None
    assert a.reason(env, action=env.stop_action, probs=move_most) == "arrive"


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


def _spread(env: GraphNavEnv, weights: list[float]) -> np.ndarray:
    """A distribution over the env's actions putting ``weights`` on its first valid actions, 0 elsewhere."""
    p = np.zeros(int(env.action_space.n))
    valid = np.flatnonzero(env.action_mask())
    assert valid.size >= len(weights)
    p[valid[: len(weights)]] = weights
    return p / p.sum()


def test_uncertain_rule_compares_over_the_valid_actions(house_env: GraphNavEnv) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 1})
    a = Assistant(_rules(uncertain=1.0))
    k = int(env.action_mask().sum())
    assert 2 < k < 40  # a handful of moves out of hundreds of actions
    uniform = _spread(env, [1.0] * k)
    assert a.reason(env, 0, probs=uniform) == "uncertain"  # gap 0 < 1 (over the whole vector it would be ~4)
    assert np.log(env.action_space.n) - entropy(uniform) > 1.0  # type: ignore[attr-defined]

    # at the threshold: a two-level distribution whose gap log k - H crosses 1.0 between these two
    def gap(top: float) -> float:
        return float(np.log(k) - entropy([top] + [(1 - top) / (k - 1)] * (k - 1)))

    tops = np.linspace(1.0 / k, 0.999, 4000)
    crossing = tops[np.argmax([gap(t) >= 1.0 for t in tops])]
    below, above = crossing - 1e-3, crossing + 1e-3
    assert gap(below) < 1.0 <= gap(above)
    assert a.reason(env, 0, probs=_spread(env, [below] + [(1 - below) / (k - 1)] * (k - 1))) == "uncertain"
    assert a.reason(env, 0, probs=_spread(env, [above] + [(1 - above) / (k - 1)] * (k - 1))) is None
    assert a.reason(env, 0, probs=None) is None


@pytest.mark.parametrize("bad", ["short", "negative", "sum"])
def test_a_policy_that_is_not_a_distribution_over_the_actions_is_refused(house_env: GraphNavEnv, bad: str) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 1})
    p = _spread(env, [0.5, 0.5])
    if bad == "short":
        p = p[:-1]
    elif bad == "negative":
        p[np.flatnonzero(p)[0]] = -0.5
        p[np.flatnonzero(p > 0)[0]] = 1.5
    else:
        p = p * 0.9
    with pytest.raises(ConfigError, match="policy_probs"):
        Assistant(_rules(uncertain=1.0)).reason(env, 0, probs=p)


def test_unmoved_rule_fires_after_exactly_mu_steps_in_place(house_env: GraphNavEnv) -> None:
    env = house_env
    obs, _ = env.reset(seed=0, options={"episode": 1})
    a = Assistant(_rules(unmoved=3))
    here = int(obs["node"])
    for _ in range(2):
        env.step(here)  # invalid: stays
    assert a.reason(env, 0) is None  # two steps in place: just below μ = 3
    env.step(here)
    assert a.reason(env, 0) == "unmoved"


def test_unmoved_fires_for_an_agent_that_stays_on_purpose() -> None:
    env = make("asknav", seed=0, episodes=3, actions="local")
    assert isinstance(env, GraphNavEnv)
    env.reset(seed=0, options={"episode": 0})
    a = Assistant(AskRules.preset("akcr", deviate=None, uncertain=None, arrive=False))
    for k in range(9):
        assert a.reason(env, env.stay_action) is None, k
        _, _, _, _, info = env.step(env.stay_action)  # a valid action that stays at the viewpoint
        assert not info["invalid"]
    assert a.reason(env, env.stay_action) == "unmoved"  # μ = 9 steps


def test_presets() -> None:
    akcr, vnla = PRESETS["akcr"], PRESETS["vnla"]
    assert (akcr.deviate, akcr.uncertain, akcr.unmoved, akcr.arrive, akcr.why_not, akcr.budget) == (
        8.0,
        1.0,
        9,
        True,
        False,
        10,
    )
    assert vnla.why_not and (vnla.deviate, vnla.uncertain, vnla.unmoved) == (8.0, 1.0, 9)
    assert AskRules() == akcr and AskRules.preset("akcr", budget=0).budget == 0
    with pytest.raises(ConfigError, match="akcr"):
        AskRules.preset("hanna")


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


@pytest.mark.parametrize("actions", ["global", "local"])
def test_intervention_is_one_shortest_path_step_and_spends_budget(actions: str) -> None:
    env = AskForHelp(make("house", seed=0, episodes=3, actions=actions), _rules(uncertain=1.0, budget=2))
    obs, info = env.reset(seed=0, options={"episode": 0})
    assert info["budget"] == 2 and info["asks"] == 0
    base = env.unwrapped
    assert isinstance(base, GraphNavEnv)
    asked = []
    for _ in range(4):
        env.policy_probs = _spread(base, [1.0] * int(base.action_mask().sum()))  # a confused agent: uniform
        expected = shortest_path_action(base)
        before = base.state.node  # type: ignore[union-attr]
        d_before = base.state.distance[before]  # type: ignore[union-attr]
        stay = int(obs["node"]) if actions == "global" else base.stay_action
        obs, _, terminated, truncated, info = env.step(stay)  # the agent would stay put
        asked.append(info["asked"])
        if info["asked"]:
            s = base.state
            assert s is not None and info["action"] == expected
            assert s.node in s.scene.graph.neighbor_indices(before)  # one hop, never a multi-hop jump
            assert s.distance[s.node] < d_before  # closer to the goal
        if terminated or truncated:
            break
    assert asked[:3] == ["uncertain", "uncertain", None] and info["budget"] == 0
    assert info["asks"] == 2 and info["ask_counts"]["uncertain"] == 2 and sum(info["ask_counts"].values()) == 2
