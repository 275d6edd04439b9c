"""Non-learned zone math of AZHP: the adaptive zone number (eq. 5) and the heuristic partition (eq. 11).

Pure functions on plain arrays, so tests can check them by hand.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError

AZHP_RATIO = 0.3
"""AZHP Table 5a / Sec. 4.2: ratio = 0.3."""
AZHP_THR_D = 6.0
"""AZHP Table 5b / Sec. 4.2: distance threshold THR_d = 6 (metres)."""


def zone_number(visit_len: int, ratio: float = AZHP_RATIO) -> int:
    """N_z = ⌈visit_len · ratio⌉ (AZHP eq. 5), at least 1 zone.

    ``ratio = 0`` gives one zone (the Base-Net row of Table 5a: no partition).

    Examples:
        >>> zone_number(7), zone_number(10, 0.3), zone_number(4, 0.0)
        (3, 3, 1)
    """
    if not 0.0 <= ratio <= 1.0:
        raise ConfigError("ratio", ratio, fix="AZHP's ratio lies in [0, 1] (0.3 in the paper)")
    return max(1, math.ceil(visit_len * ratio - 1e-9))


def heuristic_centres(visit_len: int, n_zones: int) -> list[int]:
    """Evenly spaced centres by visit order (AZHP eq. 11).

    ī_k = round(1 + (k − 0.5)·step), step = (visit_len − 1) / N_z; returns 0-based positions in the
    visit order.

    Examples:
        >>> heuristic_centres(7, 3)
        [1, 3, 5]
        >>> heuristic_centres(1, 1)
        [0]
    """
    if visit_len < 1 or n_zones < 1:
        raise ConfigError("visit_len", visit_len, fix="at least one visited node and one zone")
    step = (visit_len - 1) / n_zones
    # Python's round() rounds halves to even; eq. 11 means ordinary rounding
    return [min(visit_len, math.floor(1 + (k - 0.5) * step + 0.5)) - 1 for k in range(1, n_zones + 1)]


def heuristic_partition(
    distances: NDArray[np.floating], visit_order: Sequence[int], n_zones: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The eq. 11 labels: centres evenly spaced along the visit order, every node to its nearest centre.

    Args:
        distances: ``(N, N)`` distances e between the nodes of G_t.
        visit_order: Node indices in the order they were visited (the trajectory without repeats).
        n_zones: N_z.

    Returns:
        ``centres`` (``(K,)`` node indices, K = min(N_z, distinct centres)) and ``labels`` (``(N,)``:
        the position in ``centres`` of each node's zone, z̄_j = argmin_{i ∈ ī} e_ij).
    """
    centres = np.array(_centre_nodes(visit_order, n_zones), dtype=np.int64)
    labels = np.argmin(np.asarray(distances)[:, centres], axis=1).astype(np.int64)
    return centres, labels


def heuristic_partitions(
    distances: NDArray[np.floating],
    visit_orders: Sequence[Sequence[int]],
    n_zones: Sequence[int],
    sizes: Sequence[int],
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:func:`heuristic_partition` of a padded batch of graphs at once (the same centres and labels).

    Args:
        distances: ``(S, N, N)``, graph ``j``'s in its first ``sizes[j]`` rows and columns.
        visit_orders: Per graph, its nodes in the order they were visited.
        n_zones: Per graph, N_z.
        sizes: Per graph, its nodes.

    Returns:
        ``centres`` ``(S, K)`` (−1 pads graphs with fewer zones) and ``labels`` ``(S, N)`` (0 at padding).
    """
    picked = [_centre_nodes(order, k) for order, k in zip(visit_orders, n_zones, strict=True)]
    s, n = len(picked), distances.shape[1]
    centres = np.full((s, max(map(len, picked))), -1, np.int64)
    for j, c in enumerate(picked):
        centres[j, : len(c)] = c
    to_centre = np.take_along_axis(np.asarray(distances), np.maximum(centres, 0)[:, None, :].repeat(n, 1), axis=2)
    to_centre[np.broadcast_to(centres[:, None, :] < 0, to_centre.shape)] = np.inf
    labels = to_centre.argmin(axis=2)  # ties: the first centre, as np.argmin over one graph's centres
    labels[np.arange(n)[None, :] >= np.asarray(sizes)[:, None]] = 0
    return centres, labels.astype(np.int64)


def _centre_nodes(visit_order: Sequence[int], n_zones: int) -> list[int]:
    """Eq. 11's centres as node indices: evenly spaced along the visit order, each once."""
    order = list(dict.fromkeys(visit_order))
    picks = [order[p] for p in heuristic_centres(len(order), min(n_zones, len(order)))]
    return list(dict.fromkeys(picks))
