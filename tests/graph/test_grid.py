"""Grid worlds: transitions, the admissible heuristic, and optimal A*."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.errors import ConfigError, NodeNotFound
from kgnav.graph.grid import EAST, FORWARD, LEFT, NORTH, RIGHT, STAY, GridWorld, astar, heuristic


@st.composite
def worlds(draw: st.DrawFn) -> GridWorld:
    rows = draw(st.lists(st.integers(1, 7), min_size=1, max_size=6))
    offsets = [draw(st.integers(0, 3)) for _ in rows]
    return GridWorld(rows, offsets)


def test_counts_like_sf_odnav() -> None:
    rows = [6 + (i % 22) for i in range(46)]
    world = GridWorld(rows)
    assert world.num_cells == sum(rows)
    assert world.num_states == 4 * sum(rows)
    env2 = GridWorld([27] * 30 + [16] * 2)
    assert (env2.num_cells, env2.num_states) == (842, 3368)


def test_actions() -> None:
    w = GridWorld([2, 1])
    s = w.state((0, 0), EAST)
    assert w.step(s, STAY) == s
    assert w.heading_of(w.step(s, LEFT)) == NORTH  # type: ignore[arg-type]
    assert w.step(w.step(s, RIGHT), RIGHT) == w.state((0, 0), 3)  # type: ignore[arg-type]
    assert w.cell_of(w.step(s, FORWARD)) == (0, 1)  # type: ignore[arg-type]
    assert w.step(w.state((0, 1), EAST), FORWARD) is None
    assert w.step(w.state((0, 1), 2), FORWARD) is None  # row 1 has only column 0


@settings(max_examples=40, deadline=None)
@given(worlds(), st.data())
def test_heuristic_admissible_and_astar_optimal(world: GridWorld, data: st.DataObject) -> None:
    s = data.draw(st.integers(0, world.num_states - 1))
    g = data.draw(st.integers(0, world.num_states - 1))
    true = world.step_distances[s, g]
    if np.isfinite(true):
        assert heuristic(world, s, g) <= true
        path = astar(world, s, g)
        assert len(path) - 1 == true
        assert all(b in world.transitions[a, [FORWARD, LEFT, RIGHT]] for a, b in zip(path[:-1], path[1:], strict=True))


def test_cell_graph() -> None:
    g = GridWorld([3, 2]).cell_graph()
    assert g.num_nodes == 5 and g.num_edges == 5
    assert g.distance("0,0", "1,1") == pytest.approx(3.0)


def test_bad_grids() -> None:
    with pytest.raises(ConfigError):
        GridWorld([3, 0])
    with pytest.raises(ConfigError):
        GridWorld([3, 3], offsets=[0])
    with pytest.raises(NodeNotFound):
        GridWorld([2]).state((5, 5), 0)
