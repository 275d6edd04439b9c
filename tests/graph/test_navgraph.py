"""NavGraph: exact shortest paths, views that copy nothing, neighbourhoods, components."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.errors import DataFormatError, NodeNotFound, NoPathError
from kgnav.graph import NavGraph
from kgnav.graph.convert import to_networkx
from tests.graph.strategies import geometric_graphs


def line_graph() -> NavGraph:
    pos = [[0, 0, 0], [3, 4, 0], [3, 8, 0], [10, 10, 0]]
    return NavGraph.from_edges(["a", "b", "c", "d"], pos, [("a", "b"), ("b", "c")], name="line")


@settings(max_examples=60, deadline=None)
@given(geometric_graphs())
def test_distances_equal_networkx(g: NavGraph) -> None:
    expected = dict(nx.all_pairs_dijkstra_path_length(to_networkx(g)))
    for i, u in enumerate(g.ids):
        for j, v in enumerate(g.ids):
            want = expected[u].get(v, np.inf)
            assert (
                g.distances[i, j] == pytest.approx(want, abs=1e-9) if np.isfinite(want) else np.isinf(g.distances[i, j])
            )


@settings(max_examples=60, deadline=None)
@given(geometric_graphs(min_nodes=2), st.data())
def test_paths_are_valid_and_shortest(g: NavGraph, data: st.DataObject) -> None:
    u, v = data.draw(st.sampled_from(g.ids)), data.draw(st.sampled_from(g.ids))
    if not np.isfinite(g.distance(u, v)):
        with pytest.raises(NoPathError):
            g.shortest_path(u, v)
        return
    path = g.shortest_path(u, v)
    assert path[0] == u and path[-1] == v
    assert all(g.has_edge(a, b) for a, b in zip(path[:-1], path[1:], strict=True))
    assert g.path_length(path) == pytest.approx(g.distance(u, v), abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(geometric_graphs(min_nodes=2), st.data())
def test_view_copies_nothing_and_induces_edges(g: NavGraph, data: st.DataObject) -> None:
    members = data.draw(st.lists(st.sampled_from(g.ids), min_size=1, unique=True))
    view = g.subgraph(members)
    assert view.parent is g
    assert sorted(view.ids) == sorted(members)
    # only an index array is held; the parent's arrays are shared, not copied
    assert set(vars(view)) == {"parent", "nodes"}
    pairs, _ = view.edge_array()
    member_set = set(members)
    expected = {(a, b) for a, b in to_networkx(g).edges if a in member_set and b in member_set}
    got = {(g.ids[a], g.ids[b]) for a, b in pairs}
    assert {frozenset(e) for e in got} == {frozenset(e) for e in expected}
    sub = view.to_navgraph()
    assert sub.num_edges == len(expected)
    assert np.all(view.distances() <= sub.distances + 1e-9)  # parent paths may leave the view


@settings(max_examples=40, deadline=None)
@given(geometric_graphs(), st.integers(0, 4), st.data())
def test_k_hop_matches_networkx(g: NavGraph, k: int, data: st.DataObject) -> None:
    u = data.draw(st.sampled_from(g.ids))
    expected = nx.single_source_shortest_path_length(to_networkx(g), u, cutoff=k)
    assert set(g.k_hop(u, k)) == set(expected)


@settings(max_examples=40, deadline=None)
@given(geometric_graphs())
def test_components_partition_nodes(g: NavGraph) -> None:
    comps = g.components()
    flat = [v for c in comps for v in c]
    assert sorted(flat) == sorted(g.ids)
    expected = sorted(len(c) for c in nx.connected_components(to_networkx(g)))
    assert sorted(len(c) for c in comps) == expected
    assert [len(c) for c in comps] == sorted((len(c) for c in comps), reverse=True)


def test_basic_questions() -> None:
    g = line_graph()
    assert (g.num_nodes, g.num_edges) == (4, 2)
    assert g.distance("a", "c") == pytest.approx(9.0)
    assert g.neighbors("b") == ["a", "c"]
    assert g.k_hop("a", 1) == ["a", "b"]
    assert np.isinf(g.distance("a", "d"))
    assert g.components() == [["a", "b", "c"], ["d"]]
    assert not g.pos.flags.writeable and not g.distances.flags.writeable


def test_all_pairs_cached_and_methods_agree() -> None:
    g = line_graph()
    first = g.all_pairs()
    assert g.all_pairs() is first
    fresh = NavGraph(g.ids, g.pos, g.indptr, g.indices, g.weights)
    np.testing.assert_allclose(fresh.all_pairs("FW")[0], first[0])


def test_bad_input_is_typed() -> None:
    g = line_graph()
    with pytest.raises(NodeNotFound, match="'zz'"):
        g.index("zz")
    with pytest.raises(NoPathError, match="'a' to 'd'"):
        g.shortest_path("a", "d")
    with pytest.raises(DataFormatError, match="not adjacent"):
        g.path_length(["a", "c"])
    with pytest.raises(DataFormatError, match="self loop"):
        NavGraph.from_edges(["a"], [[0, 0, 0]], [("a", "a")])
    with pytest.raises(DataFormatError, match="length"):
        NavGraph.from_edges(["a", "b"], [[0, 0, 0], [0, 0, 0]], [("a", "b")])
    with pytest.raises(DataFormatError, match="duplicate"):
        NavGraph.from_edges(["a", "a"], [[0, 0, 0], [1, 0, 0]], [])
    with pytest.raises(NodeNotFound):
        NavGraph.from_edges(["a"], [[0, 0, 0]], [("a", "b")])


def test_path_length_ignores_repeats() -> None:
    g = line_graph()
    assert g.path_length(["a", "a", "b", "b", "c"]) == pytest.approx(9.0)
