"""The continuous ObjectNav env: collisions, eq. 2's terms, success (within 1 m and in view), the record."""

from __future__ import annotations

import json
import math
from collections import Counter

import numpy as np
import pytest

from kgnav.envs.objectnav import GOALS, LEFT, MOVE, PAPER_GOAL_COUNTS, STOP, make_objectnav
from kgnav.envs.objectnav_tasks import ObjectNavTasks, goal_mix
from kgnav.errors import ConfigError
from kgnav.metrics import episode_metrics


@pytest.fixture
def env():  # type: ignore[no-untyped-def]
    e = make_objectnav(seed=1, episodes=6, per_house=3, max_steps=80)
    e.reset(seed=0, options={"episode": 0})
    return e


def test_turns_cost_only_time_and_moves_follow_the_heading(env) -> None:  # type: ignore[no-untyped-def]
    x, y, theta = env.pose
    _, reward, _, _, info = env.step(LEFT)
    assert env.pose[:2] == (x, y) and math.isclose((env.pose[2] - theta) % (2 * math.pi), math.radians(30))
    assert math.isclose(reward, -0.01 + 0.0)  # R_p, no collision penalty for a turn, distance unchanged
    x, y, theta = env.pose
    before = env.distances[-1]
    _, reward, _, _, info = env.step(MOVE)
    moved = info["moved"]
    assert math.isclose(math.hypot(env.pose[0] - x, env.pose[1] - y), moved, abs_tol=1e-9)
    expected = -0.01 + (before - info["distance"]) + (-0.25 if moved < 0.125 else 0.0)
    assert math.isclose(reward, expected, abs_tol=1e-6)


def test_a_wall_stops_the_robot_with_the_collision_penalty(env) -> None:  # type: ignore[no-untyped-def]
    hr = env.raster
    label = hr.raster.label
    ahead = np.zeros_like(hr.free)
    ahead[:, :-8] = label[:, 8:] == 1  # a wall 0.4 m east of the cell
    rows, cols = np.nonzero(hr.free & ahead)
    res, origin = hr.raster.resolution, hr.raster.origin
    x, y = origin[0] + (cols[0] + 0.5) * res, origin[1] + (rows[0] + 0.5) * res
    env.pose = (x, y, 0.0)  # facing east, at the wall
    env.distances[-1] = env._distance()
    moved = []
    for _ in range(6):
        _, reward, _, _, info = env.step(MOVE)
        moved.append(info["moved"])
    assert moved[-1] == 0.0 and reward <= -0.25  # pressed against the wall: no move, R_c
    assert env._free(env.pose[0], env.pose[1])


def test_success_needs_the_goal_region_and_the_goal_in_view(env) -> None:  # type: ignore[no-untyped-def]
    ep = env.episode
    rows, cols = np.nonzero(env.raster.free & (ep.field == 0))
    res, origin = env.raster.raster.resolution, env.raster.raster.origin
    r, c = rows[0], cols[0]
    tr, tc = np.argwhere(ep.target)[np.argmin(np.hypot(*(np.argwhere(ep.target) - [r, c]).T))]
    x, y = origin[0] + (c + 0.5) * res, origin[1] + (r + 0.5) * res
    env.pose = (x, y, math.atan2(tr - r, tc - c) + math.pi)  # in the region, facing away
    obs = env._observation()
    facing_away = env._succeeds(obs)
    env.pose = (x, y, math.atan2(tr - r, tc - c))  # facing the goal
    _, reward, terminated, _, info = env.step(STOP)
    assert terminated and info["success"] and reward > 9.0
    assert not facing_away or env.raster.raster.height.max() == 0  # facing away: not in view
    m = episode_metrics(info["episode"])
    assert m["sr"] == 1.0 and 0.0 <= m["spl"] <= 1.0 and info["episode"].target in GOALS


def test_bad_actions(env) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="action"):
        env.step(7)


def test_the_geodesic_teacher_mostly_succeeds() -> None:
    from kgnav.envs import wrap

    env = wrap(make_objectnav(seed=0, episodes=20), ["teacher"])
    wins = 0
    for i in range(20):
        _, info = env.reset(seed=i, options={"episode": i})
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(info["teacher"].action)
            done = terminated or truncated
        wins += bool(info["success"])
    assert wins >= 16  # 91 of 100 (seed 0, sized houses); the rest stall in a corner of the free space


def test_cli_renders_the_semantic_map(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from kgnav.cli import main

    out = tmp_path / "map.png"
    assert (
        main(
            [
                "run",
                "--env",
                "objectnav",
                "--planner",
                "random",
                "--episodes",
                "3",
                "--quiet",
                "--out",
                str(tmp_path / "p.json"),
            ]
        )
        == 0
    )
    assert main(["render", "--env", "objectnav", "--planner", "oracle", "--episode", "1", "--out", str(out)]) == 0
    assert out.is_file() and out.stat().st_size > 10_000


def test_options_pick_the_goal_and_the_pose_and_bad_ones_are_refused() -> None:
    from kgnav.errors import NodeNotFound

    env = make_objectnav(seed=1, episodes=6, per_house=3)
    _, info = env.reset(seed=0, options={"episode": 0})
    held = [g for g in GOALS if env.tasks._target(env.raster, GOALS.index(g)).any()]
    obs, info = env.reset(seed=0, options={"episode": 0, "goal": held[0]})
    assert GOALS[int(obs["goal"])] == held[0] and info["task"].instruction == f"Find a {held[0]}."
    with pytest.raises(NodeNotFound, match="bed, counter, shower"):
        env.reset(seed=0, options={"episode": 0, "goal": "piano"})
    with pytest.raises(ConfigError, match="free space"):
        env.reset(seed=0, options={"episode": 0, "pose": (-100.0, -100.0, 0.0)})


def test_a_subgoal_is_a_local_map_cell_turned_into_a_world_step_by_eqs_5_and_6() -> None:
    from gymnasium.utils.env_checker import check_env

    from kgnav.graph.semantic_map import SemanticMap

    env = make_objectnav(seed=1, episodes=6, per_house=3, max_steps=20, actions="subgoal", local_map=64)
    env.reset(seed=0, options={"episode": 0})
    assert env.action_space.n == 64 * 64 and env.stop_action == 32 * 64 + 32
    x, y, theta = env.pose
    m = SemanticMap((400, 400), origin=(x - 10.0, y - 10.0), classes=2)
    for angle in (0.3, 2.0, -2.6, math.pi):  # ahead-left, behind-left, behind-right, straight back
        px, py = x + 1.2 * math.cos(theta + angle), y + 1.2 * math.sin(theta + angle)
        m.observed[:] = False
        row, col = int((py - m.origin[1]) // 0.05), int((px - m.origin[0]) // 0.05)
        m.observed[row, col] = True
        m.labels[row, col, 0], m.conf[row, col, 0] = 1, 1.0
        cell = np.argwhere(m.crop(env.pose, size=64)[1] == 1.0)[0]  # where the point shows in the local map
        gx, gy = env.subgoal(int(cell[0]) * 64 + int(cell[1]))
        assert math.isclose(math.hypot(gx - x, gy - y), 0.25)
        beta = math.atan2(gy - y, gx - x)
        assert abs((beta - math.atan2(py - y, px - x) + math.pi) % (2 * math.pi) - math.pi) < 0.06
    _, reward, term, _, info = env.step(env.stop_action)  # the robot's own cell: stop
    assert term and info["stopped"] and env.pose == (x, y, theta)
    env.reset(seed=0, options={"episode": 0})
    ahead = 10 * 64 + 32  # 21.5 cells ahead, half a cell to the right (M even: no centre column)
    heading = theta - math.atan2(0.5, 21.5)
    reach = env.advance(x, y, heading, 0.25)
    _, reward, *_, info = env.step(ahead)
    assert math.isclose(info["moved"], reach) and math.isclose(math.cos(env.pose[2] - heading), 1.0)
    penalty = -0.25 if reach < 0.125 else 0.0
    assert math.isclose(reward, -0.01 + (env.distances[-2] - env.distances[-1]) + penalty, abs_tol=1e-6)
    with pytest.raises(ConfigError, match="local-map cell"):
        env.step(64 * 64)
    check_env(
        make_objectnav(seed=1, episodes=2, per_house=2, max_steps=5, actions="subgoal", local_map=16),
        skip_render_check=True,
    )


def test_geodesic_fields_are_cached_per_house_and_category() -> None:
    from kgnav.envs.house_raster import geodesic

    tasks = ObjectNavTasks(seed=1, episodes=6, per_house=3)
    _, hr, ep = tasks.get(0)
    again = tasks.field(ep.house, ep.goal)
    assert again is ep.field  # one field per (house, category), shared by its episodes
    fresh = geodesic(hr.free, tasks._target(hr, ep.goal), hr.raster.resolution, walls=hr.raster.label == 1)
    assert np.array_equal(fresh, again)


def test_the_goal_mix_gives_the_papers_counts_and_episodes_ask_for_them() -> None:
    assert Counter(goal_mix(687)) == Counter(PAPER_GOAL_COUNTS)
    small = goal_mix(40, seed=3)
    assert len(small) == 40 and Counter(small)["table"] == round(40 * 340 / 687)
    assert goal_mix(40, seed=3) == small and goal_mix(40, seed=4) != small  # a seeded shuffle
    tasks = ObjectNavTasks(seed=5, episodes=12, goals=goal_mix(12, seed=5))
    assert [GOALS[tasks.get(i)[2].goal] for i in range(12)] == goal_mix(12, seed=5)
    env = make_objectnav(seed=5, episodes=12, goals="paper")
    _, info = env.reset(options={"episode": 3})
    assert info["task"].instruction == f"Find a {goal_mix(12, seed=5)[3]}."
    with pytest.raises(ConfigError, match="goals"):
        ObjectNavTasks(episodes=2, goals=["table", "piano"])
    with pytest.raises(ConfigError, match="goals"):
        ObjectNavTasks(episodes=3, goals=["table"])
    with pytest.raises(ConfigError, match="goals"):
        make_objectnav(episodes=3, goals="val")


def test_the_paper_goal_counts_are_those_of_the_authors_episodes(knowledge_data_dir) -> None:  # type: ignore[no-untyped-def]
    path = knowledge_data_dir / "hspnav_vg_relations" / "objectnav_val_episodes.json"
    if not path.is_file():
        pytest.skip(f"HSPNav's episodes not found at {path}")
    episodes = json.loads(path.read_text())
    assert Counter(e["target"] for e in episodes.values()) == Counter(PAPER_GOAL_COUNTS)
