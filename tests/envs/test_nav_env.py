"""The graph navigation environment: moves along the explored map, masks, stopping, noise, step limit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.envs import DetectorNoise, GraphNavEnv, make
from kgnav.envs.teacher import shortest_path_action, stop_action
from kgnav.errors import ConfigError
from kgnav.metrics import episode_metrics


def _frontier_invariant(env: GraphNavEnv) -> None:
    s = env.state
    assert s is not None
    g = s.scene.graph
    visited = np.flatnonzero(s.visited)
    expected = set()
    for v in visited.tolist():
        expected.update(g.neighbor_indices(v).tolist())
    expected -= set(visited.tolist())
    assert set(np.flatnonzero(s.frontier).tolist()) == expected


@settings(max_examples=25, deadline=None)
@given(episode=st.integers(0, 19), seed=st.integers(0, 10_000))
def test_random_masked_actions_keep_the_trajectory_on_graph_edges(
    house_env: GraphNavEnv, episode: int, seed: int
) -> None:
    env = house_env
    obs, _ = env.reset(seed=seed, options={"episode": episode})
    rng = np.random.default_rng(seed)
    done = False
    while not done:
        moves = np.flatnonzero(obs["action_mask"][: env.stop_action])
        action = int(rng.choice(moves)) if moves.size and rng.random() < 0.9 else env.stop_action
        before = len(env.state.trajectory)  # type: ignore[union-attr]
        obs, _reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        s = env.state
        assert s is not None
        traj = s.trajectory
        for a, b in zip(traj[before - 1 : -1], traj[before:], strict=True):
            assert s.scene.graph.has_edge(s.scene.graph.ids[a], s.scene.graph.ids[b])
        if action < env.stop_action:
            assert traj[-1] == action and not info["invalid"]
            assert info["moved"] == pytest.approx(
                s.scene.graph.path_length([s.scene.graph.ids[v] for v in traj[before - 1 :]])
            )
        assert env.observation_space.contains(obs)
        _frontier_invariant(env)
    assert info["hops"] == len(env.state.trajectory) - 1  # type: ignore[union-attr]
    assert episode_metrics(info["episode"])["tl"] == pytest.approx(
        env.state.scene.graph.path_length([env.state.scene.graph.ids[v] for v in env.state.trajectory])  # type: ignore[union-attr]
    )


def test_global_moves_only_pass_through_visited_nodes(house_env: GraphNavEnv) -> None:
    env = house_env
    obs, _ = env.reset(seed=0, options={"episode": 0})
    for _ in range(6):  # walk a little, then jump back to a far frontier node
        obs, *_ = env.step(int(np.flatnonzero(obs["frontier"])[0]))
    s = env.state
    assert s is not None
    far = int(np.flatnonzero(s.frontier)[np.argmax(s.scene.graph.distances[s.node, np.flatnonzero(s.frontier)])])
    visited_before = s.visited.copy()
    start = len(s.trajectory)
    env.step(far)
    interior = s.trajectory[start:-1]
    assert all(visited_before[v] for v in interior)
    assert s.trajectory[-1] == far


def test_invalid_actions_change_nothing(house_env: GraphNavEnv) -> None:
    env = house_env
    obs, _ = env.reset(seed=0, options={"episode": 1})
    unexplored = int(np.flatnonzero((obs["visited"] | obs["frontier"]) == 0)[0])
    node = obs["node"]
    for action in (unexplored, node):
        obs, _, terminated, truncated, info = env.step(action)
        assert info["invalid"] and obs["node"] == node and not (terminated or truncated)
    empty_slot = env.stop_action + 1 + int(np.flatnonzero(obs["labels"] < 0)[0])
    _, _, terminated, _, info = env.step(empty_slot)
    assert terminated and info["invalid"] and info["episode"].pred_objid is None


def test_step_limit_truncates(house_env: GraphNavEnv) -> None:
    env = make("house", seed=0, episodes=2, max_steps=3)
    obs, _ = env.reset(seed=0, options={"episode": 0})
    outcomes = []
    for _ in range(3):
        obs, _, terminated, truncated, info = env.step(int(np.flatnonzero(obs["frontier"])[0]))
        outcomes.append((terminated, truncated))
    assert outcomes == [(False, False), (False, False), (False, True)]
    assert ("episode" in info and episode_metrics(info["episode"])["sr"] == 0.0) or info["success"]
    with pytest.raises(ConfigError):
        env.step(0)


def test_oracle_names_the_target_and_succeeds(house_env: GraphNavEnv) -> None:
    env = house_env
    for episode in range(5):
        _, info = env.reset(seed=0, options={"episode": episode})
        done = False
        while not done:
            _obs, reward, terminated, truncated, info = env.step(shortest_path_action(env))
            done = terminated or truncated
        assert terminated and info["success"] and reward == 10.0
        assert info["episode"].pred_objid == env.state.task.episode.obj_id  # type: ignore[union-attr]
        assert episode_metrics(info["episode"])["sr"] == episode_metrics(info["episode"])["rgs"] == 1.0
        assert episode_metrics(info["episode"])["spl"] == pytest.approx(1.0)


def test_stop_away_from_goal_is_penalised(house_env: GraphNavEnv) -> None:
    env = house_env
    env.reset(seed=0, options={"episode": 2})
    assert not env.at_goal(env.state.node)  # type: ignore[union-attr]
    _, reward, terminated, _, info = env.step(stop_action(env))
    assert terminated and reward == -10.0 and episode_metrics(info["episode"])["sr"] == 0.0


def test_detector_noise() -> None:
    blind = make("house", seed=0, episodes=3, noise=DetectorNoise(miss_rate=1.0))
    seeing = make("house", seed=0, episodes=3)
    a, _ = blind.reset(seed=1, options={"episode": 0})
    b, _ = seeing.reset(seed=1, options={"episode": 0})
    assert (a["labels"] < 0).all() and (b["labels"] >= 0).any()
    confused = make("house", seed=0, episodes=3, noise=DetectorNoise(confusion_rate=0.5))
    _c1, _ = confused.reset(seed=5, options={"episode": 0})
    table1 = confused.state.labels.copy()  # type: ignore[union-attr]
    _c2, _ = confused.reset(seed=5, options={"episode": 0})
    assert np.array_equal(table1, confused.state.labels)  # type: ignore[union-attr]
    clean = seeing.state.labels  # type: ignore[union-attr]
    changed = (table1 != clean) & (clean >= 0)
    assert 0.2 < changed.sum() / (clean >= 0).sum() < 0.6
    with pytest.raises(ConfigError, match="miss_rate"):
        DetectorNoise(miss_rate=1.5)


def test_neighbour_geometry_is_relative_to_heading(house_env: GraphNavEnv) -> None:
    env = house_env
    obs, _ = env.reset(seed=0, options={"episode": 3})
    s = env.state
    assert s is not None
    g = s.scene.graph
    for j, (turn, _, dist) in zip(obs["neighbours"], obs["neighbour_geometry"], strict=False):
        if j < 0:
            break
        delta = g.pos[j] - g.pos[s.node]
        absolute = np.arctan2(delta[0], delta[1])
        assert np.isclose(np.angle(np.exp(1j * (absolute - s.heading))), turn, atol=1e-5)
        assert np.isclose(dist, np.linalg.norm(delta), atol=1e-5)


@settings(max_examples=20, deadline=None)
@given(episode=st.integers(0, 19), seed=st.integers(0, 10_000))
def test_observed_geometry_after_moves_is_exact(house_env: GraphNavEnv, episode: int, seed: int) -> None:
    """After any hop the per-edge table gives what facing the state's heading gives, bit for bit."""
    from kgnav.envs.nav_env import _relative

    env = house_env
    obs, _ = env.reset(seed=seed, options={"episode": episode})
    rng = np.random.default_rng(seed)
    for _ in range(12):
        moves = np.flatnonzero(obs["action_mask"][: env.stop_action])
        obs, _, terminated, truncated, _ = env.step(int(rng.choice(moves)) if moves.size else env.stop_action)
        s = env.state
        assert s is not None
        tables = env._current
        geometry, heading = _relative(tables.direction[s.node], tables.degree[s.node], s.heading)
        assert np.array_equal(obs["neighbour_geometry"], geometry) and np.array_equal(obs["heading"], heading)
        k = tables.degree[s.node]
        assert np.array_equal(
            obs["neighbour_positions"][:k], s.scene.graph.pos[obs["neighbours"][:k]].astype(np.float32)
        )
        assert not obs["neighbour_positions"][k:].any()
        if terminated or truncated:
            break


def test_observations_never_share_memory(house_env: GraphNavEnv) -> None:
    """Users keep observations: no two steps (an invalid one repeats the state) may share an array."""
    from gymnasium.utils.passive_env_checker import data_shares_objects

    env = house_env
    obs, _ = env.reset(seed=0, options={"episode": 1})
    kept = [obs, env.step(int(obs["neighbours"][0]))[0]]
    for _ in range(2):  # invalid moves (to an unexplored node, to where it stands) repeat the state
        kept.append(env.step(env.stop_action - 1)[0])
        kept.append(env.step(int(kept[1]["node"]))[0])
    assert all(not data_shares_objects(a, b) for i, a in enumerate(kept) for b in kept[i + 1 :])
    assert all(np.array_equal(o["neighbour_geometry"], kept[1]["neighbour_geometry"]) for o in kept[2:])
    before = kept[1]["neighbour_geometry"].copy()
    kept[2]["neighbour_geometry"][:] = 99.0  # writing one observation changes no other, nor the environment
    assert np.array_equal(kept[1]["neighbour_geometry"], before)
    assert np.array_equal(env.step(env.stop_action - 1)[0]["neighbour_geometry"], before)


def test_reverie_observations_show_real_objects(reverie_env: GraphNavEnv) -> None:
    env = reverie_env
    obs, _ = env.reset(seed=0, options={"episode": 0})
    s = env.state
    assert s is not None
    seen = {env.tasks.labels[k] for k in obs["labels"] if k >= 0}
    assert len(seen) > 0
    assert all(lab == lab.strip() and "#" not in lab for lab in seen)
    target = s.task.episode.obj_id
    goal = s.scene.graph.index_of[s.task.episode.goal_viewpoints[0]]
    assert target in {s.scene.objects[k].obj_id for k in s.scene.visible[goal].tolist()}


def test_r2r_success_is_three_metres(r2r_env: GraphNavEnv) -> None:
    env = r2r_env
    env.reset(seed=0, options={"episode": 0})
    s = env.state
    assert s is not None
    assert np.array_equal(s.goal_mask, s.goal_distance < 3.0)
