"""Graph algorithms the environments and agents share, as free functions over plain graph data.

Breadth-first hop counts, the shortest path to the nearest of several goals, and the shortest path over
the explored map G_t through visited nodes only (how the global action space of DUET / AZHP moves).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .navgraph import NavGraph

__all__ = ["explored_path", "path_to_nearest", "shortest_hops"]


def shortest_hops(graph: NavGraph, start: int, goals: Sequence[int]) -> int:
    """Fewest edges from ``start`` to any of ``goals`` (breadth-first; -1 when unreachable)."""
    targets = set(goals)
    frontier, seen, hops = [start], {start}, 0
    while frontier:
        if targets.intersection(frontier):
            return hops
        nxt = []
        for u in frontier:
            for v in graph.neighbor_indices(u).tolist():
                if v not in seen:
                    seen.add(v)
                    nxt.append(v)
        frontier, hops = nxt, hops + 1
    return -1


def path_to_nearest(g: NavGraph, start: int, goals: Sequence[int]) -> tuple[str, ...]:
    """The shortest path (viewpoint ids) from ``start`` to the nearest of ``goals``."""
    nearest = min(goals, key=g.distances[start].__getitem__)
    return tuple(g.ids[v] for v in g.shortest_path_indices(start, nearest))


def explored_path(
    adjacency: Sequence[Sequence[tuple[int, float]]], visited: NDArray[np.int8], source: int, target: int
) -> list[int]:
    """The shortest path from ``source`` to ``target`` (excluding ``source``) through visited nodes only.

    ``target`` itself need not be visited (a frontier node of G_t); empty when no such path exists.

    Args:
        adjacency: ``adjacency[u]`` lists ``(v, metres)`` per neighbour.
        visited: ``(N,)`` non-zero at visited nodes.
        source: The current node.
        target: A node of the explored map.

    Examples:
        >>> adjacency = [[(1, 1.0)], [(0, 1.0), (2, 1.0)], [(1, 1.0)]]
        >>> explored_path(adjacency, np.array([1, 1, 0], np.int8), 0, 2)  # through visited node 1
        [1, 2]
        >>> explored_path(adjacency, np.array([1, 0, 0], np.int8), 0, 2)  # node 1 not visited: no way
        []
    """
    best = {source: 0.0}
    parent: dict[int, int] = {}
    heap = [(0.0, source)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == target:
            break
        if d > best[u] or (u != source and not visited[u]):
            continue
        for v, w in adjacency[u]:
            nd = d + w
            if (visited[v] or v == target) and nd < best.get(v, np.inf):
                best[v], parent[v] = nd, u
                heapq.heappush(heap, (nd, v))
    if target not in parent:
        return []
    path = [target]
    while path[-1] in parent and parent[path[-1]] != source:
        path.append(parent[path[-1]])
    return path[::-1]
