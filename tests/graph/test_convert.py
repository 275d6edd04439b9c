"""Round trips through networkx, scipy.sparse and PyG."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from kgnav.errors import DataFormatError
from kgnav.graph import NavGraph
from kgnav.graph.convert import from_networkx, from_pyg, from_scipy, to_networkx, to_pyg, to_scipy
from tests.graph.strategies import geometric_graphs


def assert_same(a: NavGraph, b: NavGraph) -> None:
    assert a.ids == b.ids
    np.testing.assert_allclose(a.pos, b.pos)
    pa, wa = a.edge_array()
    pb, wb = b.edge_array()
    np.testing.assert_array_equal(pa, pb)
    np.testing.assert_allclose(wa, wb)


@settings(max_examples=30, deadline=None)
@given(geometric_graphs())
def test_networkx_round_trip(g: NavGraph) -> None:
    assert_same(from_networkx(to_networkx(g)), g)


@settings(max_examples=30, deadline=None)
@given(geometric_graphs())
def test_scipy_round_trip(g: NavGraph) -> None:
    matrix = to_scipy(g)
    assert matrix.nnz == 2 * g.num_edges
    assert_same(from_scipy(matrix, g.ids, g.pos), g)


@settings(max_examples=20, deadline=None)
@given(geometric_graphs())
def test_pyg_round_trip(g: NavGraph) -> None:
    data = to_pyg(g)
    assert data.edge_index.shape == (2, 2 * g.num_edges)
    assert data.edge_attr.shape == (2 * g.num_edges, 1)
    assert tuple(data.pos.shape) == (g.num_nodes, 3)
    assert_same(from_pyg(data), g)


def test_attributes_survive_networkx() -> None:
    g = NavGraph.from_edges(["a", "b"], [[0, 0, 0], [1, 0, 0]], [("a", "b")], attrs={"height": [1.5, 1.4]})
    back = from_networkx(to_networkx(g))
    np.testing.assert_allclose(back.attrs["height"], [1.5, 1.4])


def test_asymmetric_scipy_rejected() -> None:
    import scipy.sparse as sp

    with pytest.raises(DataFormatError, match="symmetric"):
        from_scipy(sp.csr_matrix(np.array([[0, 1.0], [0, 0]])), ["a", "b"], np.zeros((2, 3)))
