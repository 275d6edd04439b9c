"""How the AZHP agent reads observations and pads every running episode's explored map into one batch.

Each slot's explored map and per-node sums live in shared blocks (:class:`~kgnav.graph.explored.ExploredMaps`,
:class:`~kgnav.graph.explored.SlotArrays`), so that a batch of observations is read by one set of array
operations; :meth:`ExploredBatching._batch` pads the episodes' maps G_t into the navigator's input.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from kgnav.graph.explored import ExploredMaps, SlotArrays
from kgnav.planners.base import Obs
from kgnav.systems.azhp.model import NODE_EXTRA, AZHPConfig
from kgnav.systems.azhp.state import EpisodeMemory

__all__ = ["ExploredBatching", "add_in_order"]


def add_in_order(target: NDArray[Any], index: NDArray[np.int64], values: NDArray[Any]) -> None:
    """``np.add.at(target, index, values)`` with the same result bit for bit, for rows of many columns.

    Each target row receives its values in the order they are listed, as with ``np.add.at``; the additions
    run as one vectorised ``+=`` per rank (every row's first value, then every row's second, ...), whose
    indices are distinct, instead of ``np.add.at``'s element-wise loop (about 5 ms for 1,000 rows of 256).
    """
    if not len(index):
        return
    order = np.argsort(index, kind="stable")
    sorted_index = index[order]
    start = np.flatnonzero(np.r_[True, sorted_index[1:] != sorted_index[:-1]])
    counts = np.diff(np.r_[start, len(index)])
    rank = np.arange(len(index)) - np.repeat(start, counts)
    by_rank = np.argsort(rank, kind="stable")
    for rows in np.split(order[by_rank], np.searchsorted(rank[by_rank], np.arange(1, int(counts.max())))):
        target[index[rows]] += values[rows]


class ExploredBatching:
    """The observation-reading and batching part of :class:`~kgnav.systems.azhp.agent.AZHPAgent`."""

    cfg: AZHPConfig
    device: torch.device
    episodes: dict[int, EpisodeMemory]
    label_table: NDArray[np.float32]
    maps: ExploredMaps
    arrays: SlotArrays
    _label_match: NDArray[np.float32]

    def _visit(self, ep: EpisodeMemory, obs: Obs, info: dict[str, Any]) -> EpisodeMemory:
        """The step count, the visit order and the labels seen here (the part of a read that is per episode)."""
        ep.hops = int(info.get("hops", 0))
        node = int(obs["node"])
        if ep.order[node] == 0:  # first visit
            ep.visit_order.append(node)
            ep.order[node] = len(ep.visit_order) / 15.0
            ep.feat[node, self.cfg.text_dim + 7] = ep.order[node]
        ep.labels = np.asarray(obs["labels"])
        return ep

    def _observe_batch(self, slots: Sequence[int], obs: Sequence[Obs], infos: Sequence[dict[str, Any]]) -> None:
        """:meth:`observe` for every slot of a batch: the maps and label sums updated by batched array operations."""
        td = self.cfg.text_dim
        for s, o, info in zip(slots, obs, infos, strict=True):
            self._visit(self.episodes[s], o, info)
        if any(self.episodes[s].map is not self.maps.maps.get(s) for s in slots):  # memories not in the blocks
            for s, o in zip(slots, obs, strict=True):
                ep = self.episodes[s]
                if ep.map.update(o):
                    self._read_labels(ep)
            return
        _, (rows, nodes, labs) = self.maps.update(slots, obs)
        if not rows.size:
            return
        # _read_labels for the whole batch: each (slot, node) target gets its labels in one map's order
        slot_of = np.asarray(slots, np.int64)[rows]
        at = slot_of * self.arrays.capacity[1] + nodes
        emb, count, best, match = (self.arrays.flat(k) for k in ("emb", "count", "best", "match"))
        label_match = self._label_match[slot_of, labs]
        add_in_order(emb, at, self.label_table[labs])
        np.add.at(count, at, 1.0)
        np.add.at(match, at, label_match)
        np.maximum.at(best, at, label_match)
        at = np.unique(at)
        counts = np.maximum(count[at], 1)
        feat = self.arrays.flat("feat")
        feat[at, :td] = emb[at] / counts[:, None]
        feat[at, td + 8] = count[at] / 10.0
        feat[at, td + 9] = best[at]
        feat[at, td + 10] = match[at] / counts

    def _read_labels(self, ep: EpisodeMemory) -> None:
        """Add the labels newly seen at each node to its sums (each (node, label) pair once)."""
        rows, labs = ep.map.fresh
        if not rows.size:
            return
        add_in_order(ep.emb, rows, self.label_table[labs])
        np.add.at(ep.count, rows, 1.0)
        np.add.at(ep.match, rows, ep.label_match[labs])
        np.maximum.at(ep.best, rows, ep.label_match[labs])
        nodes = np.unique(rows)
        count = np.maximum(ep.count[nodes], 1)
        td, feat = self.cfg.text_dim, ep.feat
        feat[nodes, :td] = ep.emb[nodes] / count[:, None]
        feat[nodes, td + 8] = ep.count[nodes] / 10.0
        feat[nodes, td + 9] = ep.best[nodes]
        feat[nodes, td + 10] = ep.match[nodes] / count

    def _batch(self, slots: Sequence[int], obs: Sequence[Obs]) -> dict[str, Any]:
        """Pad the slots' G_t into ``(b, N, F)`` node features, positions, masks and current positions.

        The nodes' rows (:attr:`EpisodeMemory.feat`, positions, flags) are gathered from the shared blocks for
        the whole batch at once (per slot where a memory owns its arrays); the columns that depend on where
        the agent stands are computed for the whole batch at once.
        """
        b = len(slots)
        eps = [self.episodes[s] for s in slots]
        nodes_of = [o["node"] for o in obs]
        sizes = {len(o["visited"]) for o in obs}
        if len(sizes) == 1 and all(ep.map is self.maps.maps.get(s) for s, ep in zip(slots, eps, strict=True)):
            vis, fro = np.stack([o["visited"] for o in obs]), np.stack([o["frontier"] for o in obs])
            seen = (vis | fro) != 0
            r, c = np.nonzero(seen)  # row by row, each row's nodes ascending (np.flatnonzero's order)
            counts = seen.sum(1)
            at = np.asarray(slots, np.int64)[r] * self.arrays.capacity[1] + c
            node = np.fromiter((int(v) for v in nodes_of), np.int64, b)
            here_at = np.asarray(slots, np.int64) * self.arrays.capacity[1] + node
            flat = self.arrays.flat("feat")[at]
            positions = self.maps.pos.reshape(-1, 3)
            at_pos, here = positions[at], positions[here_at]
            current = np.cumsum(seen, axis=1)[np.arange(b), node] - seen[np.arange(b), node]  # = searchsorted
            visited, frontier = vis[r, c], fro[r, c]
            graphs = [
                (ep, o, nodes) for ep, o, nodes in zip(eps, obs, np.split(c, np.cumsum(counts)[:-1]), strict=True)
            ]
            return self._pad(graphs, counts, flat, at_pos, here, current, visited, frontier)
        graphs, rows, where, visited_l, frontier_l, here_l = [], [], [], [], [], []
        current = np.zeros(b, np.int64)
        for r_, (ep, o) in enumerate(zip(eps, obs, strict=True)):
            vis, fro = o["visited"], o["frontier"]
            nodes = np.flatnonzero(vis | fro)
            node_ = int(o["node"])
            graphs.append((ep, o, nodes))
            rows.append(ep.feat[nodes])
            where.append(ep.map.pos[nodes])
            visited_l.append(vis[nodes])
            frontier_l.append(fro[nodes])
            here_l.append(ep.map.pos[node_])
            current[r_] = int(np.searchsorted(nodes, node_))
        counts = np.fromiter((len(g[2]) for g in graphs), np.int64, b)
        return self._pad(
            graphs,
            counts,
            np.concatenate(rows),
            np.concatenate(where),
            np.stack(here_l),
            current,
            np.concatenate(visited_l),
            np.concatenate(frontier_l),
        )

    def _pad(
        self,
        graphs: list[tuple[EpisodeMemory, Obs, NDArray[np.int64]]],
        ks: NDArray[np.int64],
        flat: NDArray[np.float32],
        at: NDArray[np.float64],
        here: NDArray[np.float64],
        current: NDArray[np.int64],
        visited: NDArray[Any],
        frontier: NDArray[Any],
    ) -> dict[str, Any]:
        """The padded batch from the rows' node features ``flat``, positions and flags, concatenated row by row."""
        b, n, td = len(graphs), int(ks.max()), self.cfg.text_dim
        rel = (at - np.repeat(here, ks, axis=0)) / 10.0
        start = np.cumsum(ks) - ks
        flat[:, td] = visited
        flat[:, td + 1] = frontier
        flat[start + current, td + 2] = 1.0
        flat[:, td + 3 : td + 6] = rel
        flat[:, td + 6] = np.linalg.norm(rel, axis=1)
        mask = np.arange(n) < ks[:, None]
        feats = np.zeros((b, n, td + NODE_EXTRA), np.float32)
        feats[mask] = flat
        pos = np.zeros((b, n, 3), np.float32)
        pos[mask] = at
        dev = self.device
        selectable = feats[:, :, td + 1] > 0  # the nodes an action may name: unvisited ones (DUET)
        arrays = {"feats": feats, "mask": mask, "current": current, "selectable": selectable}
        tensors = {k: torch.from_numpy(v).to(dev) for k, v in arrays.items()}
        return {"graphs": graphs, "n": n, "pos": pos, "current_np": current, "selectable_np": selectable, **tensors}
