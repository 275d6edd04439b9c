"""Sub-goal policies over a local semantic map: what HSPNav's server answers (Sec. III-C, Fig. 2 (b)).

A policy reads the M × M egocentric local map (:meth:`~kgnav.graph.semantic_map.SemanticMap.crop`'s frame:
row 0 ahead, the robot at the centre) as per-cell category ids (``unknown`` = K where nothing was seen)
and a target category, and picks one pixel — a sub-goal — with a score. The trained HSPNav Q-network is
one such policy; :class:`TargetOrFrontier` is the trivial one every deployment can fall back on:

- the target in view: its nearest cell;
- otherwise the nearest frontier cell (unknown, next to a seen floor cell), never the robot's own (the
  centre pixel means "no move");
- otherwise (nothing left to explore in the crop) the farthest seen floor cell.

Its score is minus the pixel's distance (m) from the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["BatchedSubgoalPolicy", "SubgoalChoice", "SubgoalPolicy", "TargetOrFrontier", "labels_of_channels"]


@dataclass(frozen=True)
class SubgoalChoice:
    """A chosen pixel ``(row, col)`` of the local map, its score, and why it was chosen."""

    row: int
    col: int
    q: float
    reason: str


class SubgoalPolicy(Protocol):
    """Picks a sub-goal pixel of a local map for a target category."""

    name: str

    def choose(
        self,
        labels: NDArray[np.integer],
        target: int,
        unknown: int,
        resolution: float,
        *,
        global_map: NDArray[np.integer] | None = None,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> SubgoalChoice:
        """The sub-goal of an ``(M, M)`` category map (``unknown`` where unseen) for category ``target``.

        ``global_map`` (category ids, ``origin`` its corner in the world) and the robot's ``pose`` are what a
        policy with an object graph reads; a ``ValueError`` whose message starts with the field is a 422.
        """


class BatchedSubgoalPolicy(SubgoalPolicy, Protocol):
    """A policy whose decisions batch: :meth:`prepare` per request, :meth:`choose_prepared` for many at once.

    The sub-goal service runs each request's :meth:`prepare` on its own and gathers concurrent requests
    into one :meth:`choose_prepared` call (one forward pass of a network;
    :class:`kgnav.serve.batching.MicroBatcher`).
    """

    def prepare(
        self,
        labels: NDArray[np.integer],
        target: int,
        unknown: int,
        resolution: float,
        *,
        global_map: NDArray[np.integer] | None = None,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> object:
        """One request's inputs, checked (a ``ValueError`` naming the field is a 422), ready to batch."""

    def choose_prepared(self, prepared: list[object]) -> list[SubgoalChoice]:
        """The sub-goal of each prepared request, in order, from one batched decision."""


def labels_of_channels(channels: NDArray[np.floating]) -> NDArray[np.int64]:
    """``(K + 1, M, M)`` confidences (the last channel "unknown") → ``(M, M)`` ids, K where unknown wins."""
    out: NDArray[np.int64] = np.argmax(channels, axis=0)
    return out


@lru_cache(maxsize=8)
def _radius(m: int) -> NDArray[np.float64]:
    r = np.arange(m) + 0.5 - m / 2
    out: NDArray[np.float64] = np.hypot(r[:, None], r[None, :])
    return out


@dataclass
class TargetOrFrontier:
    """The trivial sub-goal policy; see the module docstring.

    Attributes:
        floor: The floor category's id (free, walkable).
    """

    floor: int = 0
    name: str = "target-or-frontier"

    def choose(
        self,
        labels: NDArray[np.integer],
        target: int,
        unknown: int,
        resolution: float,
        *,
        global_map: NDArray[np.integer] | None = None,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> SubgoalChoice:
        """See the module docstring (the global map, pose and origin are not read)."""
        m = labels.shape[0]
        radius = _radius(m)
        hit = labels == target
        reason = "target"
        if not hit.any():
            unseen = labels == unknown
            floor = labels == self.floor
            near_floor = np.zeros_like(floor)
            near_floor[1:] |= floor[:-1]
            near_floor[:-1] |= floor[1:]
            near_floor[:, 1:] |= floor[:, :-1]
            near_floor[:, :-1] |= floor[:, 1:]
            hit, reason = unseen & near_floor, "frontier"
            hit[m // 2, m // 2] = False  # the robot's own cell is "no move": an explorer must move
            if not hit.any():
                if floor.any():
                    k = int(np.argmax(np.where(floor, radius, -1.0)))
                    row, col = divmod(k, m)
                    return SubgoalChoice(row, col, -float(radius[row, col] * resolution), "farthest floor")
                return SubgoalChoice(m // 2, m // 2, 0.0, "nothing seen")
        k = int(np.argmin(np.where(hit, radius, np.inf)))
        row, col = divmod(k, m)
        return SubgoalChoice(row, col, -float(radius[row, col] * resolution), reason)
