"""The vectorised all-pairs evaluation agrees with the environment's own steps."""

from __future__ import annotations

import numpy as np
import torch

from kgnav.envs.grid_env import GridNavEnv, layout
from kgnav.metrics import episode_metrics
from kgnav.systems.sfodnav.pairs import INVALID, STAYED_FAR, SUCCESS, TIMEOUT, greedy_actions, roll_all
from kgnav.systems.sfodnav.successor import sf_q


def test_all_pairs_agree_with_env_steps() -> None:
    world = layout("env1")
    torch.manual_seed(0)
    psi = torch.randn(world.num_states, 4, 16)
    psi[:, 2] += 2.0 * torch.randn(world.num_states, 1, 16)[:, 0]  # some goals pull, some do not
    goals = np.random.default_rng(0).choice(world.num_states, 40, replace=False)
    actions = greedy_actions(psi, goals, chunk=16)
    q = sf_q(psi, psi[goals[3], 2].expand(world.num_states, -1))
    assert (actions[3] == q.argmax(1).numpy()).all()
    result = roll_all(world, actions, goals, max_steps=60)
    kinds = set(np.unique(result.outcome).tolist())
    assert {SUCCESS, INVALID} <= kinds  # the random policy produces several outcomes
    env = GridNavEnv("env1", max_steps=60)
    rng = np.random.default_rng(1)
    for _ in range(300):
        g, s = int(rng.integers(len(goals))), int(rng.integers(world.num_states))
        _, info = env.reset(seed=0, options={"start": s, "goal": int(goals[g])})
        done, steps = False, 0
        while not done:
            _, _, term, trunc, info = env.step(int(actions[g, env.state]))
            done, steps = term or trunc, steps + 1
        code, moves = int(result.outcome[g, s]), int(result.moves[g, s])
        assert (info["success"] == 1.0) == (code == SUCCESS)
        if code in (SUCCESS, STAYED_FAR, INVALID):
            assert steps == moves + 1  # the stay (or the invalid move) is the last step
        else:
            assert code == TIMEOUT and steps == moves == 60
        if code == SUCCESS and s != goals[g]:
            m = episode_metrics(info["episode"])
            assert np.isclose(m["path_ratio"], moves / world.step_distances[s, goals[g]])
    summary = result.summary(world)
    assert 0.0 < summary["osr"] < 1.0 and summary["pairs"] == 40 * (world.num_states - 1)
    assert 0.0 <= summary["timeout"] + summary["invalid"] <= 1.0 - summary["osr"]


def test_exact_one_hot_successor_features_navigate_almost_everywhere() -> None:
    """Table I's ceiling: with one-hot φ the exact ψ guides the greedy policy to (nearly) every goal."""
    from kgnav.graph.grid import GridWorld
    from kgnav.systems.sfodnav.pairs import bound_rows

    world = GridWorld([12] * 10, name="square")
    images = np.random.default_rng(0).integers(0, 255, size=(world.num_states, 4, 4, 3), dtype=np.uint8)
    rows = bound_rows(world, images, gamma=0.95, max_steps=80)
    assert rows["one-hot"]["osr"] > 0.99 and rows["one-hot"]["invalid"] == 0.0
    assert rows["raw pixels"]["osr"] < rows["one-hot"]["osr"]  # noise features guide far worse
    assert rows["one-hot"]["osr_far"] > 0.99
    assert rows["raw pixels"]["locality"] < 0.5  # noise images: neighbours anywhere


def test_far_osr_counts_only_starts_outside_the_goal_cells() -> None:
    from kgnav.graph.grid import STAY, GridWorld
    from kgnav.systems.sfodnav.pairs import far_osr

    world = GridWorld([12] * 10, name="square")
    always_stay = np.full((world.num_states, world.num_states), STAY, np.int8)
    result = roll_all(world, always_stay, max_steps=10)
    assert result.summary(world)["osr"] > 0.1 and far_osr(world, result) == 0.0
