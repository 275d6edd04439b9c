"""Explored maps kept for many slots in shared arrays: one batched update equals each map's own update."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs.vector import NavVectorEnv
from kgnav.graph.explored import ExploredMap, ExploredMaps
from kgnav.systems.azhp.batch import add_in_order

HOUSES = {"seed": 0, "episodes": 40, "per_house": 4, "max_steps": 12}


def _maps_equal(a: ExploredMap, b: ExploredMap) -> None:
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.seen, b.seen) and np.array_equal(a.room, b.room)
    assert a.read == b.read
    assert all(np.array_equal(x, y) and x.dtype == y.dtype for x, y in zip(a.fresh, b.fresh, strict=True))


@pytest.mark.parametrize("order", ["ascending", "shuffled"])
def test_a_batched_update_equals_each_maps_own(order: str) -> None:
    from kgnav.envs.rollout import run_episodes

    venv = NavVectorEnv.make("house", 5, env_kwargs=HOUSES)
    labels = len(venv.envs[0].unwrapped.vocabulary.labels)  # type: ignore[attr-defined]
    shared = ExploredMaps(labels)
    slot_of = [0, 1, 2, 3, 4] if order == "ascending" else [3, 0, 4, 1, 2]  # sub-env r keeps map slot_of[r]
    own: dict[int, ExploredMap] = {}
    tasks: dict[int, object] = {}
    rng = np.random.default_rng(0)
    counts = {"pairs": 0, "repeats": 0}

    def start(r: int, obs: object, info: dict[str, object]) -> None:
        task = tasks[r] = info["task"]
        own[slot_of[r]] = ExploredMap(task.node_actions, labels)  # type: ignore[attr-defined]
        shared.start(slot_of[r], task.node_actions)  # type: ignore[attr-defined]

    def decide(running: list[int], obs: list[dict], infos: list[dict]) -> tuple[list[int], None]:  # type: ignore[type-arg]
        new, (rows, nodes, labs) = shared.update([slot_of[r] for r in running], obs)
        actions = []
        for j, (r, o) in enumerate(zip(running, obs, strict=True)):
            s = slot_of[r]
            assert new[j] == own[s].update(o)
            counts["repeats"] += not new[j]
            _maps_equal(shared.maps[s], own[s])
            mine = rows == j  # the batch's pairs of this row are the map's fresh pairs, in its order
            assert np.array_equal(nodes[mine], own[s].fresh[0]) and np.array_equal(labs[mine], own[s].fresh[1])
            task = tasks[r]
            ok = np.flatnonzero(o["action_mask"][: task.node_actions])  # type: ignore[attr-defined]
            actions.append(int(rng.choice(ok)) if len(ok) else int(task.stop_action))  # type: ignore[attr-defined]
        counts["pairs"] += len(rows)
        return actions, None  # wandering, coming back to read viewpoints again

    run_episodes(venv, [(i, i) for i in range(5)], start, decide)
    assert counts["pairs"] > 50 and counts["repeats"] > 0


def test_growing_moves_every_live_map_to_the_new_arrays() -> None:
    shared = ExploredMaps(4)
    first = shared.start(0, 3)
    first.pos[1] = (1.0, 2.0, 3.0)
    first.seen[2, 1] = True
    grown = shared.start(5, 8)  # more slots and more nodes: new arrays
    assert shared.capacity == (6, 8) and len(grown.pos) == 8
    assert shared.maps[0].pos.base is shared.pos and np.array_equal(shared.pos[0, 1], (1.0, 2.0, 3.0))
    assert shared.seen[0, 2, 1] and not shared.seen[5].any()
    first.pos[0] = 7.0  # the old map object is the live one, viewing the new arrays
    assert shared.pos[0, 0, 0] == 7.0
    again = shared.start(0, 3)  # a new episode in slot 0 forgets the last one
    assert not again.pos.any() and not again.seen.any() and (again.room == -1).all() and not again.read


@pytest.mark.parametrize("index", [np.array([3, 3, 0, 7, 3, 0, 7, 7, 7]), np.array([5, 1, 2]), np.zeros(0, np.int64)])
def test_add_in_order_is_np_add_at_bit_for_bit(index: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    target = rng.standard_normal((9, 33)).astype(np.float32) * 1e3
    values = rng.standard_normal((len(index), 33)).astype(np.float32)
    expected = target.copy()
    np.add.at(expected, index, values)
    add_in_order(target, index, values)
    assert np.array_equal(target, expected)
    if len(index) > 3:  # the order matters in float32: summing in another order gives other bits here
        other = rng.standard_normal((9, 33)).astype(np.float32) * 1e3
        swapped = other.copy()
        np.add.at(swapped, index[::-1], values[::-1])
        reordered = other.copy()
        add_in_order(reordered, index, values)
        assert not np.array_equal(swapped, reordered)
