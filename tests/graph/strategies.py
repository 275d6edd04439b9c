"""Hypothesis strategies for random geometric navigation graphs."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from kgnav.graph import NavGraph


@st.composite
def geometric_graphs(draw: st.DrawFn, min_nodes: int = 1, max_nodes: int = 25) -> NavGraph:
    """Random points in a 20 m box, joined when closer than a random radius (possibly disconnected)."""
    n = draw(st.integers(min_nodes, max_nodes))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 20, size=(n, 3))
    pos[:, 2] = rng.choice([0.0, 3.0], size=n)
    radius = draw(st.floats(2.0, 12.0))
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    rows, cols = np.nonzero(np.triu(d < radius, k=1))
    return NavGraph.from_edges([f"v{i}" for i in range(n)], pos, np.stack([rows, cols], axis=1), name=f"rand{seed}")
