"""SF-ODNav grid worlds: the paper's layouts, actions, invalid moves, success, rendered images."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs import GridNavEnv
from kgnav.envs.grid_env import ENV1_ROWS, all_pairs, layout
from kgnav.errors import ConfigError, UnknownComponent
from kgnav.graph.grid import EAST, FORWARD, LEFT, NORTH, RIGHT, STAY


def test_layouts_match_the_paper() -> None:
    env1 = layout("env1")
    assert (len(env1.rows), env1.num_cells, env1.num_states) == (46, 592, 2368)
    assert min(ENV1_ROWS) == 6 and max(ENV1_ROWS) == 27
    assert 4 * sum(ENV1_ROWS[:14]) == 1320 and 4 * sum(ENV1_ROWS[14:]) == 1048  # SF-ODNav Sec. IV-C split
    env2 = layout("env2")
    assert (len(env2.rows), env2.num_cells, env2.num_states) == (32, 842, 3368)  # row counts, not the text's 844
    with pytest.raises(UnknownComponent):
        layout("env3")


@pytest.fixture(scope="module")
def env() -> GridNavEnv:
    return GridNavEnv("env1", max_steps=30)


def test_turns_and_forward(env: GridNavEnv) -> None:
    w = env.world
    start = w.state((5, 3), EAST)
    env.reset(seed=0, options={"start": start, "goal": w.state((0, 0), NORTH)})
    _, r, terminated, _, info = env.step(FORWARD)
    assert info["cell"] == (5, 4) and r == -0.04 and not terminated
    env.step(LEFT)
    assert w.heading_of(env.state) == NORTH
    env.step(RIGHT)
    assert w.heading_of(env.state) == EAST


def test_invalid_forward_fails_or_stays() -> None:
    fail = GridNavEnv("env1", invalid="fail")
    w = fail.world
    corner = w.state((0, 0), NORTH)
    fail.reset(seed=0, options={"start": corner, "goal": corner + 8})
    _, _, terminated, _, info = fail.step(FORWARD)
    assert terminated and info["invalid"] and info["success"] == 0.0
    stay = GridNavEnv("env1", invalid="stay")
    stay.reset(seed=0, options={"start": corner, "goal": corner + 8})
    _, _, terminated, _, info = stay.step(FORWARD)
    assert not terminated and info["invalid"] and stay.state == corner
    with pytest.raises(ConfigError):
        GridNavEnv("env1", invalid="bounce")  # type: ignore[arg-type]


def test_stay_ends_with_the_three_cell_rule(env: GridNavEnv) -> None:
    w = env.world
    env.reset(seed=0, options={"start": w.state((10, 5), EAST), "goal": w.state((12, 8), NORTH)})
    _, _, terminated, _, info = env.step(STAY)
    assert terminated and info["success"] == 1.0  # 2 rows and 3 columns away
    env.reset(seed=0, options={"start": w.state((10, 5), EAST), "goal": w.state((14, 5), NORTH)})
    _, _, terminated, _, info = env.step(STAY)
    assert terminated and info["success"] == 0.0


def test_reaching_the_goal_pays_one(env: GridNavEnv) -> None:
    w = env.world
    goal = w.state((5, 4), EAST)
    env.reset(seed=0, options={"start": w.state((5, 3), EAST), "goal": goal})
    _, r, terminated, _, _ = env.step(FORWARD)
    assert r == 1.0 and terminated
    assert env.optimal_steps() == 1


def test_images_are_deterministic_and_distinct() -> None:
    a, b = GridNavEnv("env1", scene_seed=3), GridNavEnv("env1", scene_seed=3)
    assert np.array_equal(a.images(100), b.images(100))
    images = a.images.all()
    assert images.shape == (2368, 32, 96, 3) and images.dtype == np.uint8
    flat = images.reshape(len(images), -1).astype(np.int64)
    assert len(np.unique(flat[:400], axis=0)) == 400  # every state looks different
    # neighbouring states (same cell, other heading) differ more than a state and itself re-rendered
    assert np.abs(flat[0] - flat[1]).mean() > 0
    assert not np.array_equal(GridNavEnv("env1", scene_seed=4).images(100), images[100])


def test_all_pairs() -> None:
    w = layout("env1")
    pairs = all_pairs(w, np.random.default_rng(0), n=50)
    assert len(pairs) == 50 and all(0 <= s < w.num_states and 0 <= g < w.num_states for s, g in pairs)
