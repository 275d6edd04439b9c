"""The map-building explorers on objectnav: knowledge leads the frontier towards objects related to the goal."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs.objectnav import GOALS, make_objectnav
from kgnav.planners import make_planner
from kgnav.planners.continuous_frontier import ContinuousFrontier


@pytest.fixture(scope="module")
def task():  # type: ignore[no-untyped-def]
    env = make_objectnav(seed=1, episodes=2, max_steps=30)
    _, info = env.reset(seed=0, options={"episode": 0})
    return info["task"]


def test_room_priors_rank_bathroom_things_for_a_toilet(task) -> None:  # type: ignore[no-untyped-def]
    rel = make_planner("knowledge").goal_relatedness(task)
    labels = list(task.vocabulary.labels)
    toilet = rel[GOALS.index("toilet")]
    assert rel.shape == (len(GOALS), len(labels)) and toilet[labels.index("toilet")] == pytest.approx(1.0)
    assert toilet[labels.index("bathtub")] >= 0.5 > toilet[labels.index("dishwasher")]
    assert rel[GOALS.index("bed")][labels.index("nightstand")] >= 0.5 > rel[GOALS.index("bed")][labels.index("oven")]
    assert make_planner("frontier").goal_relatedness(task) is None


def test_frontier_cells_near_a_leading_object_come_first(task) -> None:  # type: ignore[no-untyped-def]
    labels = list(task.vocabulary.labels)
    goal = GOALS.index("toilet")
    rel = make_planner("knowledge").goal_relatedness(task)
    explorer = ContinuousFrontier(task, relatedness=rel)
    frontier = np.zeros((60, 60), bool)
    frontier[5, 5:10] = frontier[50, 50:55] = True  # two frontiers, 6 m apart
    top = np.zeros((60, 60), np.int16)
    seen = np.ones((60, 60), bool)
    top[48, 48] = labels.index("bathtub")  # beside the second one
    led = explorer._led(frontier, seen, top, goal)
    assert led[50, 50:55].all() and not led[5].any()
    top[48, 48] = labels.index("dishwasher")  # a kitchen thing leads nowhere for a toilet
    assert (explorer._led(frontier, seen, top, goal) == frontier).all()
    top[48, 48] = labels.index("bathtub")
    seen[48, 48] = False  # nor does an object not yet seen
    assert (explorer._led(frontier, seen, top, goal) == frontier).all()
    assert (ContinuousFrontier(task)._led(frontier, np.ones_like(seen), top, goal) == frontier).all()


def test_the_knowledge_planner_explores_objectnav() -> None:
    env = make_objectnav(seed=1, episodes=2, max_steps=30)
    obs, info = env.reset(seed=0, options={"episode": 1})
    planner = make_planner("knowledge")
    planner.reset(info["task"], obs, info, seed=0)
    done, steps = False, 0
    while not done:
        obs, _, term, trunc, info = env.step(planner.act(obs, info))
        done, steps = term or trunc, steps + 1
    assert steps >= 1 and planner.explorer.relatedness is not None and info["episode"].steps == steps


def test_the_trivial_subgoal_policy_never_answers_its_own_cell_for_a_frontier() -> None:
    from kgnav.planners.subgoal import TargetOrFrontier

    unknown, m = 10, 32
    labels = np.zeros((m, m), np.int16)  # seen floor everywhere ...
    labels[m // 2, m // 2] = unknown  # ... but under the robot (the camera's blind spot)
    choice = TargetOrFrontier().choose(labels, target=5, unknown=unknown, resolution=0.05)
    assert (choice.row, choice.col) != (m // 2, m // 2) and choice.reason == "farthest floor"
    labels[:, :3] = unknown  # a real frontier on the left
    choice = TargetOrFrontier().choose(labels, target=5, unknown=unknown, resolution=0.05)
    assert choice.reason == "frontier" and choice.col == 2
    labels[m // 2, m // 2] = 5  # the target under the robot: stop (the centre)
    assert (TargetOrFrontier().choose(labels, 5, unknown, 0.05).row, choice.reason) == (m // 2, "frontier")
