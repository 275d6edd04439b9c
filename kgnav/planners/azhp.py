"""The AZHP agent: B episodes' explored maps G_t as one padded batch, zone actions, low-level steps, grounding.

Each decision: every running episode's G_t (visited and frontier nodes of its observation; a node's
label feature is the mean embedding of the labels reported for it from the viewpoints it was seen from,
as DUET averages views) is padded into one batch and goes through the cross-modal navigator in one
forward pass. Per episode, when a new sub-goal is due (first step, the SSM score ≥ THR_S, every
``switch_every`` steps for the fixed switcher, or an exhausted zone), G_t is partitioned into N_z zones
(learned SZP or eq. 11) and one is selected (GZS or a heuristic) — batched over the episodes that switch —
and the agent moves to its centre (AZHP Sec. 3.3) when ``move_to_centre`` is on; otherwise it picks a node
of the current zone (eq. 9), which newly seen nodes join. Stopping grounds the target among the visible
objects. Moves to a chosen node follow the environment's shortest path over G_t.

:class:`AZHPAgent` holds no environment: it reads each episode's :class:`~kgnav.contract.TaskSpec` and,
when learning, the teacher's signals in ``info["teacher"]`` (the ``teacher`` wrapper). :meth:`AZHPAgent.act`
returns the actions and a typed :class:`AZHPStep` — logits, values and the labels of every loss of AZHP
eq. 15 and of the hierarchical TD actor-critic (eqs. 1-4) — which :mod:`kgnav.train.azhp` turns into losses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn
from torch.nn.utils.rnn import pad_sequence

from kgnav.contract import Requirements, TaskSpec, Vocabulary, require
from kgnav.errors import IncompatibleAgent
from kgnav.graph.explored import ExploredMaps, SlotArrays
from kgnav.nn.azhp import NODE_EXTRA, AZHPConfig, AZHPModel
from kgnav.nn.checkpoint import load_model
from kgnav.nn.szp import centre_probs
from kgnav.nn.zones import heuristic_partitions, zone_number
from kgnav.text import HashingEncoder

from .azhp_state import IGNORE, AZHPStep, EpisodeMemory
from .base import Obs, Planner

Mode = Literal["argmax", "sample", "teacher"]


@dataclass
class ZoneProposal:
    """A partition of G_t for some rows of a batch, with its zone scores.

    Attributes:
        rows: The batch rows, one per partition.
        centres: ``(s, K)`` zone centres (positions in G_t; −1 pads).
        assign: ``(s, N)`` each node's zone.
        scores: ``(s, K)`` zone scores (GZS or the heuristic; masked at invalid zones).
        valid: ``(s, K)`` zones that may be selected (real, and leaving a node to visit where any does).
        zp: Per row, log P of each node's eq. 11 zone (learned SZP; ``None`` otherwise).
    """

    rows: list[int]
    centres: Tensor
    assign: Tensor
    scores: Tensor
    valid: Tensor
    zp: list[Tensor | None]

    def subset(self, rows: list[int]) -> ZoneProposal:
        """The proposal of some of its rows."""
        at = [self.rows.index(r) for r in rows]
        i = torch.tensor(at, device=self.centres.device)
        return ZoneProposal(
            list(rows), self.centres[i], self.assign[i], self.scores[i], self.valid[i], [self.zp[k] for k in at]
        )


@dataclass
class _EncodedGroup:
    """Instructions of episodes that decide together, encoded with gradients in one call (:meth:`AZHPAgent._grouped`).

    ``episodes``: each slot's :class:`EpisodeMemory` when encoded (a slot that starts another episode leaves
    the group); ``rows``: each slot's row of the tensors; ``memory``: each navigator layer's keys and values.
    """

    version: tuple[tuple[int, int], ...]
    episodes: dict[int, EpisodeMemory]
    rows: dict[int, int]
    tokens: Tensor
    sentence: Tensor
    mask: Tensor
    memory: list[tuple[Tensor, Tensor]]


def _rows(t: Tensor, rows: list[int]) -> tuple[Tensor, ...]:
    """The rows of ``t``, taken by one index (its backward is one copy, not a zero tensor per row)."""
    if not rows:  # most decisions switch no zone and name no object
        return ()
    return t.index_select(0, torch.tensor(rows, dtype=torch.long, device=t.device)).unbind(0)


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


class AZHPAgent:
    """Runs an :class:`AZHPModel` on a batch of episodes of one vocabulary; see the module docstring.

    Args:
        model: The network.
        vocabulary: The environment's label vocabulary (label embeddings are computed once).
        device: Where the model's tensors live (``"cpu"`` or ``"cuda"``).
    """

    def __init__(self, model: AZHPModel, vocabulary: Vocabulary, device: str | torch.device = "cpu") -> None:
        self.model, self.cfg, self.vocabulary = model, model.config, vocabulary
        self.device = torch.device(device)
        self.encoder = HashingEncoder(dim=self.cfg.text_dim)
        labels = list(vocabulary.labels)
        table = self.encoder.encode_labels(labels) if labels else np.zeros((1, self.cfg.text_dim))
        self.label_table = np.asarray(table, np.float32)
        self.labels = torch.tensor(self.label_table, device=self.device)
        self.episodes: dict[int, EpisodeMemory] = {}
        # every slot's explored map and per-node sums live in shared blocks, so that a batch of observations is
        # read by one set of array operations (each episode keeps views of its rows)
        td = self.cfg.text_dim
        self.maps = ExploredMaps(len(labels))
        block = np.float32, 0.0
        self.arrays = SlotArrays(
            emb=((td,), *block),
            count=((), *block),
            best=((), *block),
            match=((), *block),
            feat=((td + NODE_EXTRA,), *block),
        )
        self._label_match = np.zeros((0, len(self.label_table)), np.float32)  # per slot: its episode's match
        self._instruction_cache: dict[str, tuple[Tensor, NDArray[np.float32]]] = {}
        # without gradients, per slot: the instruction's tokens with each navigator layer's keys and values,
        # (L, D + 4 D) padded, its sentence feature and length, and the weight versions that made them
        self._encoded: dict[int, tuple[tuple[int, int], ...]] = {}
        width = self.cfg.dim * (1 + 2 * self.cfg.layers)
        self._memory = torch.zeros(0, 0, width, device=self.device)
        self._sentence = torch.zeros(0, self.cfg.dim, device=self.device)
        self._lengths = torch.zeros(0, dtype=torch.long, device=self.device)
        self._graph: _EncodedGroup | None = None  # with gradients: the episodes' instructions encoded together

    # ------------------------------------------------------------------ episode state
    def reset(self, task: TaskSpec, obs: Obs, slot: int = 0) -> None:
        """Start an episode in ``slot``: encode the instruction, forget the map and the zone."""
        tokens, match = self._tokens(str(obs["instruction"]))
        if slot >= len(self._label_match):
            grown = np.zeros((max(slot + 1, 2 * len(self._label_match)), self._label_match.shape[1]), np.float32)
            grown[: len(self._label_match)] = self._label_match
            self._label_match = grown
        self._label_match[slot] = match
        self.episodes[slot] = EpisodeMemory(
            task,
            tokens,
            match,
            self.cfg.text_dim,
            explored=self.maps.start(slot, task.node_actions),
            arrays=(self.arrays, slot),
        )
        self._encoded.pop(slot, None)

    def _tokens(self, instruction: str) -> tuple[Tensor, NDArray[np.float32]]:
        """The instruction's token vectors and each label's match to it (computed once per instruction text)."""
        hit = self._instruction_cache.get(instruction)
        if hit is not None:
            return hit
        _, vectors = self.encoder.encode_tokens(instruction)
        if not len(vectors):
            vectors = np.zeros((1, self.cfg.text_dim), np.float32)
        tokens = torch.tensor(vectors, dtype=torch.float32, device=self.device)
        match = (self.labels @ tokens.T).max(dim=1).values.clamp(min=0)  # max cosine to any token (unit vectors)
        if len(self._instruction_cache) >= 4096:  # a bound for long runs over many instructions
            self._instruction_cache.clear()
        self._instruction_cache[instruction] = hit = (tokens, match.cpu().numpy())
        return hit

    def episode(self, slot: int = 0) -> EpisodeMemory:
        """The memory of the episode in ``slot`` (zones over time, for pictures and tests)."""
        return self.episodes[slot]

    def observe(self, obs: Obs, info: dict[str, Any], slot: int = 0) -> None:
        """Read an observation into the slot's memory without deciding (a teacher-forced prefix)."""
        ep = self._visit(self.episodes[slot], obs, info)
        if ep.map.update(obs):
            self._read_labels(ep)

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

    # ------------------------------------------------------------------ the batch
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

    @staticmethod
    def _distances(batch: dict[str, Any], rows: Sequence[int]) -> NDArray[np.float32]:
        """``(len(rows), N, N)`` straight-line metres between the nodes of those rows of the batch.

        Computed when a partition needs them (most decisions keep their zone), the same entries as for the
        whole batch.
        """
        pos = batch["pos"][np.asarray(rows, np.int64)]
        squared = np.zeros(pos.shape[:2] + pos.shape[1:2], pos.dtype)
        for axis in range(pos.shape[-1]):  # per coordinate, contiguous (S, N, N): the same sums, several times faster
            c = pos[..., axis]
            d = c[:, :, None] - c[:, None, :]
            squared += d * d
        return np.sqrt(squared, out=squared)

    def _instructions(self, slots: Sequence[int]) -> tuple[Tensor, Tensor, Tensor, list[tuple[Tensor, Tensor]] | None]:
        """The slots' instructions, padded, with each navigator layer's cross-attention keys and values.

        Returns token features I, sentence features Î, the token mask and the keys and values (``None``:
        the navigator projects them).

        Without gradients (rollouts, evaluation) each episode's instruction is encoded and projected once,
        when it first decides, and kept while the weights stay unchanged (their versions are checked). With
        gradients, the episodes deciding together are encoded and projected in one call with its graph,
        which their later decisions index (the episodes of a training update, until the optimizer changes
        the weights or a slot starts an episode): the gradients of ``token_in`` and the projections then
        flow through one graph instead of one per decision. A backward between two decisions of an episode
        without a weight update frees that graph; call :meth:`release` after such a backward.
        """
        if torch.is_grad_enabled():
            return self._grouped(slots)
        version = self._weights_version()
        stale = [s for s in slots if self._encoded.get(s) != version]
        if stale:
            tokens, sentence, mask = self._encode(stale)
            kv = torch.cat([tokens, *(t for pair in self.model.navigator.memory(tokens) for t in pair)], dim=-1)
            self._grow(max(stale) + 1, kv.shape[1], kv.shape[-1])
            for r, (s, k) in enumerate(zip(stale, mask.sum(1).tolist(), strict=True)):
                self._memory[s, :k] = kv[r, :k]
                self._memory[s, k:] = 0.0
                self._sentence[s] = sentence[r]
                self._lengths[s] = k
                self._encoded[s] = version
        first = slots[0]
        contiguous = list(slots) == list(range(first, first + len(slots)))
        rows = slice(first, first + len(slots)) if contiguous else torch.tensor(slots, device=self.device)
        lengths = self._lengths[rows]  # a slice is a view: no copy of the buffers
        length = int(lengths.max())
        kv = self._memory[rows, :length]
        token_mask = torch.arange(length, device=self.device) < lengths[:, None]
        d = self.cfg.dim
        tokens, *rest = (kv[..., j * d : (j + 1) * d] for j in range(kv.shape[-1] // d))
        memory = [(rest[2 * j], rest[2 * j + 1]) for j in range(len(rest) // 2)]
        return tokens, self._sentence[rows], token_mask, memory

    def _weights_version(self) -> tuple[tuple[int, int], ...]:
        """The identities and versions of the weights an encoded instruction depends on.

        Those are ``token_in``'s and each navigator layer's cross-attention in-projection (its key and value
        rows); new tensors or in-place updates change the result. They are looked up on every call, so a
        replaced module or parameter is seen too.
        """
        weights = [*self.model.token_in.parameters()]
        for layer in self.model.navigator.layers:
            attention = layer.multihead_attn
            assert isinstance(attention, nn.MultiheadAttention)
            weights += [w for w in (attention.in_proj_weight, attention.in_proj_bias) if w is not None]
        return tuple((id(w), w._version) for w in weights)

    def _grouped(self, slots: Sequence[int]) -> tuple[Tensor, Tensor, Tensor, list[tuple[Tensor, Tensor]]]:
        """:meth:`_instructions` with gradients: the slots' rows of their group's encoding (made if missing)."""
        version, group = self._weights_version(), self._graph
        if (
            group is None
            or group.version != version
            or any(group.episodes.get(s) is not self.episodes[s] for s in slots)
        ):
            tokens, sentence, mask = self._encode(slots)
            memory = self.model.navigator.memory(tokens)
            episodes, rows = {s: self.episodes[s] for s in slots}, {s: r for r, s in enumerate(slots)}
            self._graph = _EncodedGroup(version, episodes, rows, tokens, sentence, mask, memory)
            return tokens, sentence, mask, memory
        at = [group.rows[s] for s in slots]
        if at == list(range(len(group.rows))):
            return group.tokens, group.sentence, group.mask, group.memory
        index = torch.tensor(at, device=self.device)
        mask = group.mask.index_select(0, index)
        length = int(mask.sum(1).max())  # padded to these slots' longest instruction, as encoding them would

        def cut(t: Tensor) -> Tensor:
            return t.index_select(0, index)[:, :length]

        memory = [(cut(k), cut(v)) for k, v in group.memory]
        return cut(group.tokens), group.sentence.index_select(0, index), mask[:, :length], memory

    def release(self) -> None:
        """Forget the instructions encoded with gradients (after a backward within episodes: :meth:`_instructions`)."""
        self._graph = None

    def _encode(self, slots: Sequence[int]) -> tuple[Tensor, Tensor, Tensor]:
        """The slots' instructions through ``token_in``: token features, sentence features, token mask (padded)."""
        eps = [self.episodes[s] for s in slots]
        raw = pad_sequence([ep.tokens for ep in eps], batch_first=True)
        lengths = torch.tensor([len(ep.tokens) for ep in eps], device=self.device)
        token_mask = torch.arange(raw.shape[1], device=self.device) < lengths[:, None]
        tokens, sentence = self.model.encode_instruction(raw, token_mask)
        return tokens, sentence, token_mask

    def _grow(self, slots: int, length: int, width: int) -> None:
        """Make the per-slot instruction buffers hold ``slots`` slots of ``length`` tokens."""
        have_s, have_l = self._memory.shape[:2]
        if slots <= have_s and length <= have_l:
            return
        s, n = max(slots, have_s), max(length, have_l)
        memory = torch.zeros(s, n, width, device=self.device)
        memory[:have_s, :have_l] = self._memory
        sentence = torch.zeros(s, self.cfg.dim, device=self.device)
        sentence[:have_s] = self._sentence
        lengths = torch.zeros(s, dtype=torch.long, device=self.device)
        lengths[:have_s] = self._lengths
        self._memory, self._sentence, self._lengths = memory, sentence, lengths

    # ------------------------------------------------------------------ acting
    def act(
        self,
        obs: Sequence[Obs],
        infos: Sequence[dict[str, Any]],
        slots: Sequence[int] | None = None,
        *,
        mode: Mode = "argmax",
        teacher_forcing: float = 0.0,
        learn: bool = False,
        aux: bool = True,
    ) -> tuple[list[int], AZHPStep]:
        """The next environment action of each slot's episode, from one batched forward.

        Args:
            obs: One observation per slot.
            infos: Their ``info`` dictionaries (``info["teacher"]`` when learning).
            slots: The slots deciding (``0..len(obs)-1`` by default).
            mode: ``"argmax"`` (evaluation), ``"sample"`` (both levels sample: the RL phase) or ``"teacher"``
                (teacher forcing: act on the teacher's node).
            teacher_forcing: In the other modes, the probability of acting on the teacher's node instead.
            learn: Collect the labels of the losses (needs the teacher's signals).
            aux: Collect the auxiliary zone labels (L_zp, L_zs).

        Returns:
            The environment actions and the :class:`AZHPStep` of the decision.

        Called without gradients (evaluation, rollouts), the decision runs in ``torch.inference_mode``, which
        skips autograd's bookkeeping on every tensor operation (the same values; its tensors, the returned
        step's included, cannot enter a later backward).
        """
        if not torch.is_grad_enabled() and not torch.is_inference_mode_enabled():
            with torch.inference_mode():
                return self.act(obs, infos, slots, mode=mode, teacher_forcing=teacher_forcing, learn=learn, aux=aux)
        slots = list(range(len(obs))) if slots is None else list(slots)
        self._observe_batch(slots, obs, infos)
        for s, info in zip(slots, infos, strict=True):
            ep = self.episodes[s]
            ep.signal = info.get("teacher")
            if (learn or mode == "teacher" or teacher_forcing > 0) and ep.signal is None:
                raise IncompatibleAgent("azhp (training)", ep.task.kind, ["info['teacher'] (the 'teacher' wrapper)"])
        batch = self._batch(slots, obs)
        tokens, sentence, token_mask, memory = self._instructions(slots)
        mask, current, n = batch["mask"], batch["current"], batch["n"]
        h = self.model.encode_nodes(batch["feats"], mask, tokens, token_mask, memory)
        teacher_l, heuristic_l = [IGNORE] * len(slots), [IGNORE] * len(slots)
        if learn or mode == "teacher" or teacher_forcing > 0:
            sel, pos, cur = batch["selectable_np"], batch["pos"], batch["current_np"]
            for r, (ep, _, nodes) in enumerate(batch["graphs"]):
                k = len(nodes)
                from_here = np.sqrt(((pos[r, int(cur[r])] - pos[r, :k]) ** 2).sum(-1))  # the current node's distances
                teacher_l[r] = self._teacher(ep, nodes, sel[r, :k], from_here, n)
                heuristic_l[r] = self._heuristic_label(ep, nodes, sel[r, :k], n)
        teacher = torch.tensor(teacher_l, dtype=torch.long)
        heuristic = torch.tensor(heuristic_l, dtype=torch.long)
        choices = torch.full((len(slots),), IGNORE, dtype=torch.long)  # filled below
        step = AZHPStep(
            slots,
            h.new_zeros(0),
            h.new_zeros(0),
            choices,
            teacher.to(self.device),
            heuristic.to(self.device),
            h.new_zeros(0),
        )
        allowed, forced = self._zones(batch, h, sentence, step, learn, aux, mode, teacher)
        scores = self.model.navigator.head_scores(h, batch["selectable"], sentence, current)  # zones lie within it
        logits = self.model.navigator.logits(h, sentence, current, allowed, scores)
        step.logits = logits
        step.full = self.model.navigator.logits(h, sentence, current, batch["selectable"], scores) if learn else logits
        step.value = self.model.value(self.model.value_low, h, mask, sentence)
        choice = self._choose(logits, teacher, mode, teacher_forcing).tolist()
        actions = []
        for r, (ep, _, nodes) in enumerate(batch["graphs"]):
            ep.zone_steps += 1
            ep.stats["decisions"] += 1
            if forced[r] is not None:
                ep.stats["centre_moves"] += 1
                choice[r] = IGNORE
                actions.append(int(nodes[forced[r]]))
                continue
            actions.append(int(nodes[choice[r]]) if choice[r] < n else -1)
        step.choice = torch.tensor(choice, dtype=torch.long)
        self._ground(batch, sentence, actions, step, learn)
        return actions, step

    def _choose(self, logits: Tensor, teacher: Tensor, mode: Mode, teacher_forcing: float) -> Tensor:
        sampled = mode == "sample"
        dist = torch.distributions.Categorical(logits=logits) if sampled else None  # type: ignore[no-untyped-call]
        choice = (dist.sample() if dist is not None else logits.argmax(dim=1)).cpu()  # type: ignore[no-untyped-call]
        if mode == "teacher":
            return torch.where(teacher != IGNORE, teacher, choice)
        if teacher_forcing > 0:
            follow = (torch.rand(len(choice)) < teacher_forcing) & (teacher != IGNORE)
            return torch.where(follow, teacher, choice)
        return choice

    def _zones(
        self,
        batch: dict[str, Any],
        h: Tensor,
        sentence: Tensor,
        step: AZHPStep,
        learn: bool,
        aux: bool,
        mode: Mode,
        teacher: Tensor,
    ) -> tuple[Tensor, list[int | None]]:
        """The allowed-node masks (zones), and per row a forced move to a new zone's centre (or None).

        While learning, every step partitions G_t afresh for the auxiliary losses (eqs. 12-13 sum over t)
        and the SSM's label; a row that switches uses that partition. While imitating (``learn`` and not
        sampling), the zone chosen is the teacher's (authors' code: ``now_zone = zone_label``) and a row
        re-partitions when the teacher's node already belongs to another zone of the last partition.
        """
        graphs, current, selectable = batch["graphs"], batch["current"], batch["selectable_np"]
        b, n = len(graphs), batch["n"]
        forced: list[int | None] = [None] * b
        parts = self.cfg.parts
        if not parts["zones"]:
            return batch["selectable"], forced
        imitating = learn and mode != "sample"
        rows = torch.arange(b, device=self.device)
        switch_logit = self.model.ssm.logit(sentence, h[rows, current])
        switch_prob = torch.sigmoid(switch_logit).tolist()
        labels = teacher.tolist()
        fresh = self._partition(batch, h, sentence, list(range(b)), learn=True) if learn else None
        if fresh is not None:
            step.fresh = fresh
            self._auxiliary_labels(batch, fresh, step, labels, switch_logit, aux)
        switching = []
        for r, (ep, _, nodes) in enumerate(graphs):
            reason = None
            if ep.zone_mask is None:
                reason = "first"
            else:
                ep.zone_mask[nodes[~ep.known_mask[nodes]]] = True  # newly seen nodes join the current zone
                t = labels[r]
                if not (ep.zone_mask[nodes] & selectable[r, : len(nodes)]).any():
                    reason = "exhausted_switches"  # nothing left to visit in the zone: switch now
                elif imitating and t != IGNORE and t < len(nodes) and ep.assignment[nodes[t]] not in (-1, ep.zone_id):
                    reason = "teacher_switches"
                elif parts["switch"] == "ssm" and switch_prob[r] >= self.cfg.thr_s:
                    reason = "ssm_switches"
                elif ep.zone_steps >= (4 if parts["switch"] == "ssm" else 1) * self.cfg.switch_every:
                    reason = "cap_switches"
            if reason is not None:
                if reason != "first":
                    ep.stats[reason] += 1
                switching.append(r)
        if switching:
            if fresh is not None:
                part = fresh.subset(switching)
            else:  # without learning there is no fresh partition, and no L_zp term is needed
                part = self._partition(batch, h, sentence, switching, learn=False)
            centres = self._select(batch, part, h, sentence, step, learn, mode, labels, force=imitating)
            for r, centre in zip(switching, centres, strict=True):
                if self.cfg.move_to_centre and centre != int(batch["current_np"][r]):
                    forced[r] = centre
        allowed = np.zeros((b, n), bool)
        for r, (ep, _, nodes) in enumerate(graphs):
            assert ep.zone_mask is not None
            row = allowed[r]
            row[: len(nodes)] = ep.zone_mask[nodes]
            row &= selectable[r]
            if not row.any():  # the new zone has nothing left to visit either: the global action space
                row[:] = selectable[r]
            ep.known_mask[nodes] = True
        return torch.from_numpy(allowed).to(self.device), forced

    def _partition(
        self, batch: dict[str, Any], h: Tensor, sentence: Tensor, rows: list[int], learn: bool
    ) -> ZoneProposal:
        """Partition G_t of ``rows`` into N_z zones (learned SZP or eq. 11) and score the zones (GZS or heuristic).

        ``learn``: also L_zp's log-probabilities of the eq. 11 labels under SZP (``zp``); the eq. 11
        partition is computed only where SZP learns from it or replaces it.
        """
        graphs, mask = batch["graphs"], batch["mask"]
        dev, s, n = self.device, len(rows), batch["n"]
        index = torch.tensor(rows, device=dev)
        dist_np = self._distances(batch, rows)
        dist = torch.from_numpy(dist_np).to(dev)
        learned = self.cfg.parts["partition"] == "learned"
        n_z = [zone_number(len(graphs[r][0].visit_order), self.cfg.ratio) for r in rows]
        sizes = [len(graphs[r][2]) for r in rows]
        if learn or not learned:
            visits = [np.searchsorted(graphs[r][2], graphs[r][0].visit_order).tolist() for r in rows]  # all in G_t
            heur_centres, heur_labels = heuristic_partitions(dist_np, visits, n_z, sizes)
            width = heur_centres.shape[1]
            hc, hl = torch.from_numpy(heur_centres).to(dev), torch.from_numpy(heur_labels).to(dev)
        hs, ms = h.index_select(0, index), mask[index]  # index_select: a cheap backward
        zp: list[Tensor | None] = [None] * s
        if learned:
            part = self.model.szp(hs, dist, ms, torch.tensor(n_z, device=dev))
            centres, assign = part.centres, part.assign
            at = centres.clamp(min=0)
            zones = torch.gather(part.zones, 1, at[..., None].expand(-1, -1, hs.shape[-1]))
            # φ scales the centre features (the authors' ASAP-style pooling, x[perm] * fitness[perm]), so that
            # W_1-W_3 of eq. 7 learn through L_zs and the high-level policy; top-k indices alone carry no gradient
            zones = zones * torch.gather(part.phi, 1, at)[..., None]
            if learn:
                probs, _ = centre_probs(part.scores, hc, dist)  # L_zp (eq. 12) on the eq. 11 labels
                logp = torch.log(probs.gather(2, hl[..., None]).squeeze(-1).clamp(min=1e-8))
                # each row's nodes, cut from one index (one cheap backward)
                at = torch.from_numpy(np.concatenate([j * n + np.arange(k) for j, k in enumerate(sizes)])).to(dev)
                zp = list(torch.split(logp.reshape(-1).index_select(0, at), sizes))
        else:
            centres, assign = hc, hl
            one_hot = F.one_hot(hl, width).float() * ms[..., None]  # (s, N, K): each node's eq. 11 zone
            zones = (one_hot.transpose(1, 2) @ hs) / one_hot.sum(1)[..., None].clamp(min=1)
        valid = centres >= 0
        members = F.one_hot(assign, centres.shape[1]).bool()  # (s, N, K)
        open_zone = (members & batch["selectable"][index][..., None]).any(1)  # zones holding a node left to visit
        usable = valid & open_zone
        valid = torch.where(usable.any(1, keepdim=True), usable, valid)  # a zone must leave something to visit
        if self.cfg.parts["select"] == "learned":
            scores = self.model.gzs(sentence.index_select(0, index), zones, valid)
        else:  # heuristic: the zone whose mean feature is closest to the instruction's
            scores = (
                F.cosine_similarity(zones, sentence.index_select(0, index)[:, None, :], dim=-1)
                .detach()
                .masked_fill(~valid, -2.0)
            )
        return ZoneProposal(rows, centres, assign, scores, valid, zp)

    def _auxiliary_labels(
        self,
        batch: dict[str, Any],
        part: ZoneProposal,
        step: AZHPStep,
        labels: list[int],
        switch_logit: Tensor,
        aux: bool,
    ) -> None:
        """L_zp, L_zs and the SSM's label on a fresh partition (rows with one zone carry no information)."""
        assign_np, valid_np = part.assign.cpu().numpy(), part.valid.cpu().numpy()
        counts, zones = valid_np.sum(1).tolist(), part.centres.ge(0).sum(1).tolist()
        predicted = part.scores.argmax(1).tolist()
        learned_select = self.cfg.parts["select"] == "learned"
        ssm_rows, ssm_labels, zs_rows, zs_labels = [], [], [], []
        for j, r in enumerate(part.rows):
            k, t = len(batch["graphs"][r][2]), labels[r]
            zp = part.zp[j]
            if aux and zp is not None and zones[j] > 1:
                step.zp_logp.append(zp)
            if t == IGNORE or t >= k:  # no teacher's node (the teacher stops)
                continue
            zone = int(assign_np[j, t])
            if aux and learned_select and counts[j] > 1 and valid_np[j, zone]:
                zs_rows.append(j)
                zs_labels.append(zone)
            if self.cfg.parts["switch"] == "ssm":
                ssm_rows.append(r)
                ssm_labels.append(float(predicted[j] != zone))  # keep ⇔ selected zone holds it
        # GZS's scores are −inf at the invalid zones: a full row's cross-entropy is that over the valid zones
        step.zs.extend(zip(_rows(part.scores, zs_rows), zs_labels, strict=True))
        step.ssm.extend(zip(_rows(switch_logit, ssm_rows), ssm_labels, strict=True))

    def _select(
        self,
        batch: dict[str, Any],
        part: ZoneProposal,
        h: Tensor,
        sentence: Tensor,
        step: AZHPStep,
        learn: bool,
        mode: Mode,
        labels: list[int],
        force: bool = False,
    ) -> list[int]:
        """GZS (or the heuristic) picks one zone per row (the teacher's with ``force``); returns the centres."""
        learned = self.cfg.parts["select"] == "learned"
        rows, scores = part.rows, part.scores
        if mode == "sample" and learned:
            picks = torch.distributions.Categorical(logits=scores).sample()  # type: ignore[no-untyped-call]
        else:
            picks = scores.argmax(dim=1)
        picks_l, centres_np, assign_np = picks.tolist(), part.centres.cpu().numpy(), part.assign.cpu().numpy()
        if force:
            for j, r in enumerate(rows):
                t = labels[r]
                if t != IGNORE and t < len(batch["graphs"][r][2]):
                    picks_l[j] = int(assign_np[j, t])
        index = torch.tensor(rows, device=self.device)
        value_high = self.model.value(
            self.model.value_high, h.index_select(0, index), batch["mask"][index], sentence.index_select(0, index)
        )
        chosen = torch.tensor(picks_l, device=self.device)
        logp_high = torch.log_softmax(scores, 1).gather(1, chosen[:, None]).squeeze(1) if learned else None
        out = []
        step.value_high.extend(value_high.unbind(0))
        if logp_high is not None:
            step.logp_high.extend(logp_high.unbind(0))
        for j, r in enumerate(rows):
            ep, _, nodes = batch["graphs"][r]
            k, pick = len(nodes), picks_l[j]
            step.high.append(r)
            zone_of = assign_np[j, :k]
            ep.zone_mask = np.zeros(ep.task.node_actions, bool)
            ep.zone_mask[nodes[zone_of == pick]] = True
            ep.assignment[:] = -1
            ep.assignment[nodes] = zone_of
            ep.zone_id, ep.zone_steps = pick, 0
            ep.stats["partitions"] += 1
            ep.stats["zones"] += int((centres_np[j] >= 0).sum())
            ep.zones_history.append(dict(zip(nodes.tolist(), zone_of.tolist(), strict=True)))
            ep.partition_steps.append(ep.hops + 1)
            out.append(int(centres_np[j, pick]))
        return out

    def _ground(self, batch: dict[str, Any], sentence: Tensor, actions: list[int], step: AZHPStep, learn: bool) -> None:
        """Stop actions (-1 so far) become stop naming the best-scoring visible object; L_og's labels."""
        graphs = batch["graphs"]
        need = [r for r, a in enumerate(actions) if a < 0]
        if not need:
            return
        labels = np.stack([graphs[r][0].labels for r in need])
        valid = torch.from_numpy(labels >= 0).to(self.device)
        emb = self.labels[torch.from_numpy(np.maximum(labels, 0)).to(self.device)]
        scores = self.model.object_scores(emb, sentence[need], valid)
        any_valid, best = valid.any(1).tolist(), scores.argmax(1).tolist()
        og_rows, og_labels = [], []
        for j, r in enumerate(need):
            ep = graphs[r][0]
            if not any_valid[j]:
                actions[r] = ep.task.stop_action
                continue
            target = self._target_slot(ep) if learn else None
            if target is not None:
                og_rows.append(j)
                og_labels.append(target)
            actions[r] = ep.task.stop_naming(best[j])
        step.og.extend(zip(_rows(scores, og_rows), og_labels, strict=True))

    # ------------------------------------------------------------------ labels from the teacher
    @staticmethod
    def _teacher(
        ep: EpisodeMemory,
        nodes: NDArray[np.int64],
        selectable: NDArray[np.bool_],
        from_here: NDArray[np.float32],
        n: int,
    ) -> int:
        """The teacher's action as a position in G_t (``n`` = stop), over unvisited nodes only.

        The R2R teacher's node when it is unvisited; otherwise, as DUET's global teacher, the unvisited node
        minimising the way there plus its distance to the goal (the straight line from here is our cost of
        the way there); stop when nothing is left to visit.
        """
        assert ep.signal is not None
        a = ep.signal.action
        if a >= ep.task.stop_action:
            return n
        hit = int(np.searchsorted(nodes, a))
        if hit < len(nodes) and nodes[hit] == a and selectable[hit]:
            return hit
        if not selectable.any():
            return n
        cost = np.where(selectable, from_here + ep.signal.goal_distance[nodes], np.inf)
        return int(np.argmin(cost))

    @staticmethod
    def _heuristic_label(ep: EpisodeMemory, nodes: NDArray[np.int64], selectable: NDArray[np.bool_], n: int) -> int:
        """ā^π (eq. 14): the unvisited node of G_t nearest the goal (stop at a goal or with nothing to visit)."""
        assert ep.signal is not None
        if ep.signal.at_goal or not selectable.any():
            return n
        d = np.where(selectable, ep.signal.goal_distance[nodes], np.inf)
        return int(np.argmin(d))

    @staticmethod
    def _target_slot(ep: EpisodeMemory) -> int | None:
        """The label slot showing the target where stopping here succeeds (from the teacher's stop)."""
        s = ep.signal
        if s is not None and s.at_goal and ep.task.object_stop and s.stop > ep.task.stop_action:
            return s.stop - ep.task.stop_action - 1
        return None


class AZHPPlanner(Planner):
    """An AZHP checkpoint behind the planner protocol (``kgnav run --planner azhp --checkpoint FILE``).

    One episode at a time (:meth:`reset`, :meth:`act`), or many in lock-step as a
    :class:`~kgnav.contract.SlotAgent` (:meth:`reset_slot`, :meth:`act_slots`: ``kgnav run --lockstep B``),
    where each step is one batched forward for every running episode.

    Args:
        checkpoint: A run folder written by ``kgnav train azhp``.
        device: Where to run the model.
        threads: torch's threads on CPU (default 1: the runner's worker processes share the cores;
            ``None`` leaves torch's default, one per core, for a single process stepping many episodes).
        allow_partial: Load a run that has not finished its budget.
    """

    name = "azhp"
    needs = Requirements(graph=True)

    def __init__(
        self, checkpoint: str | Path, device: str = "cpu", threads: int | None = 1, allow_partial: bool = False
    ) -> None:
        self.device = device
        self.model = load_model(checkpoint, device=device, allow_partial=allow_partial)
        self.model.eval()
        if device == "cpu" and threads is not None:
            torch.set_num_threads(threads)

    def _agent(self, task: TaskSpec) -> AZHPAgent:
        agent: AZHPAgent | None = getattr(self, "agent", None)
        if agent is None or agent.vocabulary != task.vocabulary:
            self.agent = agent = AZHPAgent(self.model, task.vocabulary, self.device)
        return agent

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Start an episode."""
        super().reset(task, observation, info, seed=seed)
        with torch.no_grad():
            self._agent(task).reset(task, observation)

    def diagnostics(self) -> dict[str, float]:
        """The episode's zone diagnostics (partitions, zones per partition, switches, centre moves)."""
        return self.agent.episode().diagnostics()

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The arg-max action of both levels."""
        with torch.no_grad():
            actions, _ = self.agent.act([observation], [info])
        return actions[0]

    def reset_slot(
        self, slot: int, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None
    ) -> None:
        """Start an episode in ``slot`` (checked against :attr:`needs`, as :meth:`reset`)."""
        require(self.name, self.needs, task, info)
        with torch.no_grad():
            self._agent(task).reset(task, observation, slot)

    def act_slots(
        self, slots: Sequence[int], observations: Sequence[Obs], infos: Sequence[dict[str, Any]]
    ) -> list[int]:
        """The arg-max actions of the running ``slots``, decided in one batched forward."""
        with torch.no_grad():
            actions, _ = self.agent.act(list(observations), list(infos), list(slots))
        return list(actions)

    def slot_diagnostics(self, slot: int) -> dict[str, float]:
        """:meth:`diagnostics` of the episode in ``slot``."""
        return self.agent.episode(slot).diagnostics()


__all__ = ["IGNORE", "AZHPAgent", "AZHPConfig", "AZHPPlanner", "AZHPStep", "Mode"]
