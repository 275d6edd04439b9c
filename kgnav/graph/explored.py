"""The explored map G_t as an agent remembers it: positions, labels and rooms of the nodes seen so far.

Every agent that reads graph observations (the frontier and knowledge planners, AZHP) keeps one, as DUET
keeps its topological map: visited nodes and the frontier nodes their observations list.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ExploredMap", "neighbour_count"]

Obs = dict[str, Any]
_EMPTY = np.zeros(0, np.int64)


class ExploredMap:
    """What an agent remembers of the explored map.

    Positions of seen nodes (the observed navigable locations), the labels seen at each node
    (its own and from neighbouring viewpoints) and room ids where viewpoints carry them.
    """

    def __init__(self, max_nodes: int, num_labels: int, labels: bool = True, rooms: bool = True) -> None:
        self.labels, self.rooms = labels, rooms  # remember the labels seen, the rooms seen
        self.pos = np.zeros((max_nodes, 3))
        self.xyz: dict[int, list[float]] = {}  # the same positions as Python floats (for few candidates)
        self.seen = np.zeros((max_nodes, max(1, num_labels) if labels else 1), dtype=bool)  # (node, label) seen
        self.read: set[int] = set()  # nodes whose observation was read (it never changes)
        self.fresh: tuple[NDArray[np.int64], NDArray[np.int64]] = (_EMPTY, _EMPTY)  # (node, label) pairs first seen
        # by the last update
        self.room = np.full(max_nodes, -1, dtype=np.int64)  # room id of seen nodes (-1 unknown)

    def update(self, obs: Obs) -> bool:
        """Read an observation (once per node: a viewpoint's observation does not change); True if new."""
        node = int(obs["node"])
        self.fresh = (_EMPTY, _EMPTY)
        if node in self.read:
            return False
        self.read.add(node)
        nbrs = obs["neighbours"]
        listed = nbrs.tolist()
        k = listed.index(-1) if listed[-1] < 0 else len(listed)  # neighbours first, pads (-1) last
        js = nbrs[:k]
        here, there = obs["position"], obs["neighbour_positions"][:k]
        self.pos[node] = here
        self.pos[js] = there
        self.xyz[node] = here.tolist()
        self.xyz.update(zip(listed[:k], there.tolist(), strict=True))
        if self.labels:
            labels = obs["labels"]
            own = labels[labels >= 0]
            rows = obs["neighbour_labels"][:k]
            r, c = np.nonzero(rows >= 0)
            nodes = np.concatenate([np.full(own.size, node, np.int64), js[r]])
            labs = np.concatenate([own, rows[r, c]])
            new = ~self.seen[nodes, labs]
            nodes, labs = nodes[new], labs[new]
            if nodes.size > 1:  # a label reported twice for one node counts once
                _, first = np.unique(nodes * self.seen.shape[1] + labs, return_index=True)
                nodes, labs = nodes[first], labs[first]
            self.seen[nodes, labs] = True
            self.fresh = (nodes, labs)
        if self.rooms:
            self.room[node] = obs["room"][0]
            self.room[js] = obs["neighbour_rooms"][:k]
        return True

    def nearest(self, node: int, candidates: Sequence[int] | NDArray[np.int64]) -> int:
        """The candidate closest (straight line) to ``node``; the first listed of equally close ones.

        Squared distances are summed as (dx² + dy²) + dz² on both paths, so they agree exactly.
        """
        if len(candidates) <= 12:  # a few: plain Python is faster than numpy's call overhead
            xyz = self.xyz
            try:
                hx, hy, hz = xyz[node]
                best, best_d2 = -1, math.inf
                for v in candidates.tolist() if isinstance(candidates, np.ndarray) else candidates:
                    x, y, z = xyz[v]
                    d2 = (x - hx) * (x - hx) + (y - hy) * (y - hy) + (z - hz) * (z - hz)
                    if d2 < best_d2:
                        best, best_d2 = v, d2
                return int(best)
            except KeyError:  # a node no observation listed: its position is the array's default, 0
                pass
        delta = self.pos[candidates] - self.pos[node]
        delta *= delta
        d2 = delta[:, 0] + delta[:, 1]
        d2 += delta[:, 2]
        return int(np.asarray(candidates)[int(np.argmin(d2))])


def neighbour_count(neighbours: NDArray[np.int64]) -> int:
    """How many entries of an observation's padded ``neighbours`` are real (they come first, pads -1 last)."""
    return int(np.count_nonzero(neighbours >= 0))
