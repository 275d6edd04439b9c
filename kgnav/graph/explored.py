"""The explored map G_t as an agent remembers it: positions, labels and rooms of the nodes seen so far.

Every agent that reads graph observations (the frontier and knowledge planners, AZHP) keeps one, as DUET
keeps its topological map: visited nodes and the frontier nodes their observations list. An agent that
steps many episodes in lock-step keeps them in one :class:`ExploredMaps`, whose maps are views of shared
arrays and are updated for the whole batch by one set of array operations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ExploredMap", "ExploredMaps", "SlotArrays", "neighbour_count"]

Obs = dict[str, Any]
Fresh = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]
"""``(row, node, label)`` pairs of a batch first seen by an update."""
_EMPTY = np.zeros(0, np.int64)


class ExploredMap:
    """What an agent remembers of the explored map.

    Positions of seen nodes (the observed navigable locations), the labels seen at each node
    (its own and from neighbouring viewpoints) and room ids where viewpoints carry them.
    """

    def __init__(
        self,
        max_nodes: int,
        num_labels: int,
        labels: bool = True,
        rooms: bool = True,
        *,
        arrays: tuple[NDArray[Any], NDArray[Any], NDArray[Any]] | None = None,
    ) -> None:
        self.labels, self.rooms = labels, rooms  # remember the labels seen, the rooms seen
        if arrays is None:  # its own arrays; else views of an ExploredMaps' (positions, seen pairs, rooms)
            arrays = (
                np.zeros((max_nodes, 3)),
                np.zeros((max_nodes, max(1, num_labels) if labels else 1), bool),
                np.full(max_nodes, -1, dtype=np.int64),
            )
        self.pos: NDArray[np.float64] = arrays[0]
        self.seen: NDArray[np.bool_] = arrays[1]
        self.room: NDArray[np.int64] = arrays[2]  # room id of seen nodes (-1 unknown)
        self.xyz: dict[int, list[float]] = {}  # the same positions as Python floats (for few candidates)
        self.read: set[int] = set()  # nodes whose observation was read (it never changes)
        self.fresh: tuple[NDArray[np.int64], NDArray[np.int64]] = (_EMPTY, _EMPTY)  # (node, label) pairs first seen
        # by the last update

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


class SlotArrays:
    """Per-node arrays of many slots' episodes, one ``(slots, nodes, ...)`` block per name, grown as needed.

    :meth:`start` fills a slot's rows with each block's initial value and sets them on its owner as views
    (``owner.pos = block[slot, :n]``, ...); when a block grows, every live owner's views move to the new
    block. So per-episode code reads and writes its own arrays while batched code indexes the blocks,
    flattened, at ``slot * nodes + node``.

    Args:
        fields: Per name, the trailing shape after ``(slots, nodes)``, the dtype and the initial value.
    """

    def __init__(self, **fields: tuple[tuple[int, ...], Any, Any]) -> None:
        self.fields = fields
        self.blocks = {k: np.full((0, 0, *shape), fill, dtype) for k, (shape, dtype, fill) in fields.items()}
        self.owners: dict[int, tuple[Any, int]] = {}

    @property
    def capacity(self) -> tuple[int, int]:
        """``(slots, nodes)`` the blocks hold (``nodes`` is a slot's stride in a flattened block)."""
        slots, nodes = next(iter(self.blocks.values())).shape[:2]
        return slots, nodes

    def flat(self, name: str) -> NDArray[Any]:
        """A block as ``(slots * nodes, ...)`` (a view)."""
        block = self.blocks[name]
        return block.reshape(-1, *block.shape[2:])

    def start(self, slot: int, nodes: int, owner: Any) -> None:
        """Reset ``slot``'s rows and set them on ``owner`` as views of ``nodes`` nodes."""
        have_s, have_n = self.capacity
        if slot >= have_s or nodes > have_n:
            s, n = max(slot + 1, have_s, 2 * have_s), max(nodes, have_n)
            for k, (shape, dtype, fill) in self.fields.items():
                block = np.full((s, n, *shape), fill, dtype)
                block[:have_s, :have_n] = self.blocks[k]
                self.blocks[k] = block
            for at, (other, size) in self.owners.items():
                self._bind(at, size, other)
        for k, (_, _, fill) in self.fields.items():
            self.blocks[k][slot] = fill
        self.owners[slot] = (owner, nodes)
        self._bind(slot, nodes, owner)

    def _bind(self, slot: int, nodes: int, owner: Any) -> None:
        for k, block in self.blocks.items():
            setattr(owner, k, block[slot, :nodes])


class ExploredMaps:
    """The explored maps of many slots (lock-step episodes) in shared arrays, updated a batch at a time.

    :meth:`start` gives a slot a fresh :class:`ExploredMap` whose ``pos``, ``seen`` and ``room`` are views of
    this object's ``(slots, nodes, ...)`` arrays (:class:`SlotArrays`); :meth:`update` reads one observation
    per slot of a batch — what :meth:`ExploredMap.update` does for each, with the same results bit for bit
    (tested), but in a fixed number of array operations for the batch instead of per map. Maps updated this
    way keep no ``xyz`` cache; :meth:`ExploredMap.nearest` then takes its array path, which gives the same
    answers.

    Args:
        num_labels: The label vocabulary's size.
        labels: Remember the labels seen (as :class:`ExploredMap`).
        rooms: Remember the rooms seen.
    """

    def __init__(self, num_labels: int, labels: bool = True, rooms: bool = True) -> None:
        self.labels, self.rooms = labels, rooms
        self.width = max(1, num_labels) if labels else 1
        self.arrays = SlotArrays(
            pos=((3,), np.float64, 0.0), seen=((self.width,), bool, False), room=((), np.int64, -1)
        )
        self.maps: dict[int, ExploredMap] = {}

    @property
    def pos(self) -> NDArray[np.float64]:
        """``(slots, nodes, 3)`` every slot's node positions."""
        return self.arrays.blocks["pos"]

    @property
    def seen(self) -> NDArray[np.bool_]:
        """``(slots, nodes, labels)`` every slot's (node, label) pairs seen."""
        return self.arrays.blocks["seen"]

    @property
    def room(self) -> NDArray[np.int64]:
        """``(slots, nodes)`` every slot's room ids (-1 unknown)."""
        return self.arrays.blocks["room"]

    @property
    def capacity(self) -> tuple[int, int]:
        """``(slots, nodes)`` the arrays hold."""
        return self.arrays.capacity

    def start(self, slot: int, max_nodes: int) -> ExploredMap:
        """A fresh map for ``slot`` (a graph of ``max_nodes`` nodes), replacing the slot's last one."""
        self.maps[slot] = m = ExploredMap(max_nodes, self.width, self.labels, self.rooms)
        self.arrays.start(slot, max_nodes, m)  # its arrays become views of the slot's rows
        return m

    def update(self, slots: Sequence[int], observations: Sequence[Obs]) -> tuple[NDArray[np.bool_], Fresh]:
        """Read one observation per slot (each viewpoint once, as :meth:`ExploredMap.update`).

        Returns which rows read a new viewpoint and the batch's fresh ``(row, node, label)`` pairs, grouped by
        row and, within a row, in the order of :attr:`ExploredMap.fresh` (which is set for each map too).
        """
        new = np.zeros(len(slots), bool)
        rows: list[int] = []
        for r, (slot, o) in enumerate(zip(slots, observations, strict=True)):
            m = self.maps[slot]
            m.fresh = (_EMPTY, _EMPTY)
            node = int(o["node"])
            if node not in m.read:
                m.read.add(node)
                new[r] = True
                rows.append(r)
        if not rows:
            return new, (_EMPTY, _EMPTY, _EMPTY)
        obs = [observations[r] for r in rows]
        n = self.capacity[1]
        base = np.array([slots[r] for r in rows], np.int64) * n  # each row's first node in the flat arrays
        here = base + np.array([int(o["node"]) for o in obs], np.int64)
        nbrs = np.stack([o["neighbours"] for o in obs])
        real = np.cumprod(nbrs >= 0, axis=1).astype(bool)  # the neighbours before the first pad
        there = (base[:, None] + nbrs)[real]
        pos = self.pos.reshape(-1, 3)
        pos[here] = np.stack([o["position"] for o in obs])
        pos[there] = np.stack([o["neighbour_positions"] for o in obs])[real]
        fresh: Fresh = (_EMPTY, _EMPTY, _EMPTY)
        if self.labels:
            fresh = self._labels(rows, obs, here, nbrs, real, base)
        if self.rooms:
            room = self.room.reshape(-1)
            room[here] = [o["room"][0] for o in obs]
            room[there] = np.stack([o["neighbour_rooms"] for o in obs])[real]
        return new, fresh

    def _labels(
        self,
        rows: list[int],
        obs: list[Obs],
        here: NDArray[np.int64],
        nbrs: NDArray[np.int64],
        real: NDArray[np.bool_],
        base: NDArray[np.int64],
    ) -> Fresh:
        """Mark the labels first seen by the batch's new viewpoints; the fresh pairs, per row sorted as one map's."""
        n, width = self.capacity[1], self.width
        own = np.stack([o["labels"] for o in obs])  # (R, L)
        theirs = np.stack([o["neighbour_labels"] for o in obs])  # (R, K, L)
        r_own, c_own = np.nonzero(own >= 0)
        r_nb, k_nb, c_nb = np.nonzero((theirs >= 0) & real[..., None])
        row = np.concatenate([r_own, r_nb])
        flat = np.concatenate([here[r_own], base[r_nb] + nbrs[r_nb, k_nb]])  # slot * n + node
        labs = np.concatenate([own[r_own, c_own], theirs[r_nb, k_nb, c_nb]])
        seen = self.seen.reshape(-1, width)
        new = ~seen[flat, labs]
        row, flat, labs = row[new], flat[new], labs[new]
        # one map sorts its pairs by (node, label) and counts a pair reported twice once: so does each row here
        _, first = np.unique((row * n + flat - base[row]) * width + labs, return_index=True)
        row, flat, labs = row[first], flat[first], labs[first]
        seen[flat, labs] = True
        node = flat - base[row]
        cuts = np.searchsorted(row, np.arange(1, len(rows)))
        for m, nodes, ls in zip(
            (self.maps[s] for s in ((b // n) for b in base.tolist())),
            np.split(node, cuts),
            np.split(labs, cuts),
            strict=True,
        ):
            m.fresh = (nodes, ls)
        return np.asarray(rows, np.int64)[row], node, labs


def neighbour_count(neighbours: NDArray[np.int64]) -> int:
    """How many entries of an observation's padded ``neighbours`` are real (they come first, pads -1 last)."""
    return int(np.count_nonzero(neighbours >= 0))
