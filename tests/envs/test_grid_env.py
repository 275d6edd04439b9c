"""SF-ODNav grid worlds: the paper's layouts, actions, invalid moves, success, rendered images."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs import GridNavEnv
from kgnav.envs.grid_env import ENV1_ROWS, all_pairs, layout
from kgnav.errors import ConfigError, UnknownComponent
from kgnav.graph.grid import EAST, FORWARD, LEFT, NORTH, RIGHT, STAY, SubWorld


def test_layouts_match_the_paper() -> None:
    env1 = layout("env1")
    assert (len(env1.rows), env1.num_cells, env1.num_states) == (46, 592, 2368)
    assert min(ENV1_ROWS) == 6 and max(ENV1_ROWS) == 27
    assert 4 * sum(ENV1_ROWS[:14]) == 1320 and 4 * sum(ENV1_ROWS[14:]) == 1048  # SF-ODNav Sec. IV-C split
    env2 = layout("env2")
    assert (len(env2.rows), env2.num_cells, env2.num_states) == (32, 844, 3376)  # the text's totals (rows 31-32: 17)
    assert layout("env2-842").num_cells == 842  # the literal row counts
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
    _, r, terminated, _, info = env.step(FORWARD)
    assert r == 1.0 and not terminated and info["success"] == 0.0  # only "stay" ends a run (Sec. IV-A)
    assert env.optimal_steps() == 1
    _, _, terminated, _, info = env.step(STAY)
    assert terminated and info["success"] == 1.0 and info["episode"].stopped
    ends = GridNavEnv("env1", max_steps=30, end_at_goal=True)
    ends.reset(seed=0, options={"start": w.state((5, 3), EAST), "goal": goal})
    _, r, terminated, _, _ = ends.step(FORWARD)
    assert r == 1.0 and terminated


def test_regions_count_like_the_paper_and_share_the_parent_images() -> None:
    counts = {n: layout(n).num_states for n in ("env1", "env2", "env2-842", "X1", "X2", "E1", "E2", "E3")}
    assert counts == {
        "env1": 2368,
        "env2": 3376,
        "env2-842": 3368,
        "X1": 1320,
        "X2": 1048,
        "E1": 2368,
        "E2": 2048,
        "E3": 1328,
    }
    x2, whole = GridNavEnv("X2", scene_seed=1), GridNavEnv("env1", scene_seed=1)
    region = x2.world
    assert isinstance(region, SubWorld)
    s = 37
    assert np.array_equal(x2.images(s), whole.images(int(region.parent_state[s])))
    assert whole.world.cell_of(int(region.parent_state[s]))[0] == region.cell_of(s)[0] + 14
    # moves inside a region stay inside it: the top row of X2 has no cell to its north
    top = region.state(region.cell_of(0), NORTH)
    assert region.step(top, FORWARD) is None


def test_bad_regions_and_names() -> None:
    world = layout("env1")
    with pytest.raises(ConfigError, match="1..46"):
        SubWorld(world, rows=(40, 50))
    with pytest.raises(ConfigError, match="holds no cell"):
        SubWorld(world, rows=(20, 46), cols=(20, 27))
    with pytest.raises(ConfigError):
        SubWorld(world, rows=(5, 2))
    with pytest.raises(UnknownComponent, match="E3"):
        layout("E4")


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


def test_appearance_variants() -> None:
    from kgnav.envs.grid_images import FOREST, GridImages, ImageConfig

    cfg = ImageConfig(variants=4)
    world = layout("env1")
    images = GridImages(world, seed=2, config=cfg, appearance_seed=0)
    assert np.array_equal(images(50, 0), GridImages(world, seed=2)(50))  # variant 0 is the base view
    views = [images(50, v).astype(np.int64) for v in range(4)]
    assert all(np.abs(views[0] - v).mean() > 1 for v in views[1:])  # lighting, colour, camera differ
    other = GridImages(world, seed=2, config=cfg, appearance_seed=1)
    # held-out appearances share no render with the training ones, the base view included
    assert not any(np.array_equal(other(50, v), images(50, u)) for v in range(4) for u in range(4))
    assert np.array_equal(GridImages(world, seed=2, config=cfg, appearance_seed=1)(50, 2), other(50, 2))
    with pytest.raises(ConfigError):
        images(50, 4)
    with pytest.raises(ConfigError):
        ImageConfig(variants=0)
    forest = GridImages(layout("env2"))
    assert forest.forest[:, :16].all() and not forest.forest[:, 16:].any()  # E2 forest, E3 grassland
    env2 = layout("env2")
    in_forest, in_grass = env2.state((10, 3), NORTH), env2.state((10, 24), EAST)  # the grass view sees no forest
    before = forest(in_forest), forest(in_grass)
    forest.forest[:] = False  # the same world in the grassland palette
    forest._cache.clear()
    assert not np.array_equal(forest(in_forest), before[0]) and np.array_equal(forest(in_grass), before[1])
    assert FOREST.mean() < 80  # darker than the grassland palette


def test_nearby_states_look_alike_and_far_ones_do_not() -> None:
    """The districts make places tell apart (issue 41): raw-pixel neighbours are mostly within 3 cells."""
    import torch

    from kgnav.envs.grid_images import GridImages, ImageConfig

    world = layout("env1")

    def locality(config: ImageConfig) -> float:
        raw = torch.as_tensor(GridImages(world, config=config).all().reshape(world.num_states, -1), dtype=torch.float32)
        d = torch.cdist(raw, raw).fill_diagonal_(float("inf"))
        cells = world.cells[np.arange(world.num_states) // 4]
        near = d.topk(10, largest=False).indices.numpy()
        return float((np.abs(cells[near] - cells[:, None]) <= 3).all(-1).mean())

    districts, alike = locality(ImageConfig()), locality(ImageConfig(district=0.0, skyline=14))
    assert districts >= 0.85 and districts > alike + 0.1, (districts, alike)


def test_observations_draw_seeded_variants() -> None:
    from kgnav.envs.grid_images import ImageConfig

    def trace(seed: int) -> list[bytes]:
        env = GridNavEnv("env1", images=ImageConfig(variants=4), episodes=3)
        obs, _ = env.reset(seed=seed, options={"episode": 0})
        out = [obs["image"].tobytes()]
        for a in (LEFT, LEFT, RIGHT, RIGHT):  # turning back: the same state
            obs, *_ = env.step(a)
            out.append(obs["image"].tobytes())
        return out

    assert trace(3) == trace(3)
    first = trace(3)
    assert first[0] == first[4] and first[1] == first[3]  # within an episode a state keeps its appearance
    assert any(trace(seed) != first for seed in range(4, 9))  # other episodes draw other appearances


def test_info_names_the_valid_actions_and_the_random_planner_keeps_to_them() -> None:
    from kgnav.planners.random import RandomPlanner

    env = GridNavEnv("env1", episodes=4)
    obs, first = env.reset(seed=0, options={"episode": 0})
    wall = int(np.flatnonzero(env.world.transitions[:, FORWARD] < 0)[0])  # a state facing out of the world
    env.state = wall
    info = env._info(False, False)
    assert info["valid_actions"].tolist() == (env.world.transitions[wall] >= 0).tolist()
    assert not info["valid_actions"][FORWARD] and info["valid_actions"][STAY]
    planner = RandomPlanner()
    planner.reset(first["task"], obs, first, seed=0)
    picks = {planner.act(obs, info) for _ in range(200)}
    assert FORWARD not in picks and picks == {LEFT, STAY, RIGHT}
