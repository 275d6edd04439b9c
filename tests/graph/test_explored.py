"""Explored maps kept for many slots in shared arrays: one batched update equals each map's own update."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs.vector import NavVectorEnv
from kgnav.graph.explored import ExploredMap, ExploredMaps
from kgnav.planners.azhp import add_in_order

HOUSES = {"seed": 0, "episodes": 40, "per_house": 4, "max_steps": 12}


def _maps_equal(a: ExploredMap, b: ExploredMap) -> None:
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.seen, b.seen) and np.array_equal(a.room, b.room)
    assert a.read == b.read
    assert all(np.array_equal(x, y) and x.dtype == y.dtype for x, y in zip(a.fresh, b.fresh, strict=True))


@pytest.mark.parametrize("order", ["ascending", "shuffled"])
def test_a_batched_update_equals_each_maps_own(order: str) -> None:
    venv = NavVectorEnv.make("house", 5, env_kwargs=HOUSES)
    obs, infos = venv.begin([(i, i) for i in range(5)])
    obs, infos = list(obs), list(infos)
    tasks = [i["task"] for i in infos]
    labels = len(tasks[0].vocabulary.labels)
    shared = ExploredMaps(labels)
    slots = [0, 1, 2, 3, 4] if order == "ascending" else [3, 0, 4, 1, 2]  # slot s plays sub-env row r
    own = {s: ExploredMap(infos[r]["task"].node_actions, labels) for r, s in enumerate(slots)}
    for r, s in enumerate(slots):
        shared.start(s, infos[r]["task"].node_actions)
    rng = np.random.default_rng(0)
    running, fresh_pairs, repeats = list(range(5)), 0, 0
    for _ in range(12):
        new, (rows, nodes, labs) = shared.update([slots[r] for r in running], [obs[r] for r in running])
        for j, r in enumerate(running):
            s = slots[r]
            assert new[j] == own[s].update(obs[r])
            repeats += not new[j]
            _maps_equal(shared.maps[s], own[s])
            mine = rows == j  # the batch's pairs of this row are the map's fresh pairs, in its order
            assert np.array_equal(nodes[mine], own[s].fresh[0]) and np.array_equal(labs[mine], own[s].fresh[1])
        fresh_pairs += len(rows)
        actions = []
        for r in running:  # wander, coming back to read viewpoints again
            ok = np.flatnonzero(obs[r]["action_mask"][: tasks[r].node_actions])
            actions.append(int(rng.choice(ok)) if len(ok) else int(tasks[r].stop_action))
        still = []
        for r, (o, _, term, trunc, info) in zip(running, venv.advance(running, actions), strict=True):
            obs[r], infos[r] = o, info
            if not (term or trunc):
                still.append(r)
        running = still
        if not running:
            break
    assert fresh_pairs > 50 and repeats > 0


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
