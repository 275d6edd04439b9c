"""Completion data: 40 categories, samples whose observed cells are true and recent, and the baselines."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs.completion import IGNORE, CompletionCategories, completion_samples, fill_unknown
from kgnav.envs.objectnav import GOALS
from kgnav.envs.objectnav_tasks import ObjectNavTasks
from kgnav.errors import ConfigError


@pytest.fixture(scope="module")
def tasks() -> ObjectNavTasks:
    return ObjectNavTasks(seed=0)


@pytest.fixture(scope="module")
def categories(tasks: ObjectNavTasks) -> CompletionCategories:
    return CompletionCategories.from_houses(tasks, range(6))


def test_categories_keep_floor_wall_goals_and_the_frequent_classes(tasks, categories) -> None:  # type: ignore[no-untyped-def]
    names = categories.names
    assert len(names) == 40 and names[:2] == ("floor", "wall") and names[2:9] == GOALS and names[-1] == "other object"
    assert categories.unknown == 40
    _, hr = tasks.house(0)
    lookup = categories.lookup(hr.classes)
    assert lookup[0] == 0 and lookup[1] == 1 and lookup.max() < 40
    for k, cls in enumerate(hr.classes):  # every house class lands in exactly its category
        want = next(i for i, members in enumerate(categories.members) if cls in members)
        assert lookup[2 + k] == want
    assert "dining table" in categories.members[names.index("table")]
    with pytest.raises(ConfigError):
        CompletionCategories.from_houses(tasks, range(1), k=5)


def test_samples_see_a_recent_cone_of_true_cells_and_know_the_house(tasks, categories) -> None:  # type: ignore[no-untyped-def]
    x, y = completion_samples(tasks, range(2), categories, walks=2, steps=8, seed=3)
    assert x.shape == y.shape == (2 * 2 * 4, 128, 128) and x.dtype == np.uint8
    again, _ = completion_samples(tasks, range(2), categories, walks=2, steps=8, seed=3)
    assert (x == again).all()
    observed = x != categories.unknown
    known = y != IGNORE
    assert 0.02 < observed.mean() < 0.5  # a few frames' cones, not the whole crop
    assert (x[observed & known] == y[observed & known]).mean() > 0.95  # what was seen is (nearly always) true
    assert known.mean() > 0.5 and (y[known] < 40).all()
    assert (x < 41).all()


def test_fills(categories) -> None:  # type: ignore[no-untyped-def]
    u = categories.unknown
    x = np.full((1, 5, 5), u, np.uint8)
    x[0, 0, 0], x[0, 4, 4] = 3, 7
    near = fill_unknown(x, u, "nearest")
    assert near[0, 1, 0] == 3 and near[0, 3, 4] == 7 and (near != u).all()
    floor = fill_unknown(x, u, "floor")
    assert floor[0, 2, 2] == 0 and floor[0, 0, 0] == 3
    assert (fill_unknown(np.full((1, 3, 3), u, np.uint8), u) == 0).all()  # nothing seen: floor
    with pytest.raises(ConfigError):
        fill_unknown(x, u, "mean")


def test_saved_names_rebuild_the_same_categories(tasks, categories) -> None:  # type: ignore[no-untyped-def]
    again = CompletionCategories.from_names(categories.names, tasks.classes)
    assert again == categories  # what a checkpoint keeps is enough: no house is drawn to load one
    with pytest.raises(ConfigError, match="other object"):
        CompletionCategories.from_names(("floor", "wall", "bed"), tasks.classes)
