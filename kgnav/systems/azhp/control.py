"""How the AZHP agent controls zones: partition G_t (SZP or eq. 11), select one (GZS or a heuristic), label both.

A new sub-goal is due on the first step, when the SSM score reaches THR_S, every ``switch_every`` steps for
the fixed switcher, or when the zone is exhausted; the episodes that switch are partitioned and select
together, and while learning every row's fresh partition gives the auxiliary zone labels (AZHP eq. 15).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor

from kgnav.graph.zones import heuristic_partitions, zone_number
from kgnav.systems.azhp.model import AZHPConfig, AZHPModel
from kgnav.systems.azhp.state import IGNORE, AZHPStep, EpisodeMemory, Mode
from kgnav.systems.azhp.szp import centre_probs

__all__ = ["ZoneControl", "ZoneProposal", "batch_distances", "batch_rows"]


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


def batch_rows(t: Tensor, rows: list[int]) -> tuple[Tensor, ...]:
    """The rows of ``t``, taken by one index (its backward is one copy, not a zero tensor per row)."""
    if not rows:  # most decisions switch no zone and name no object
        return ()
    return t.index_select(0, torch.tensor(rows, dtype=torch.long, device=t.device)).unbind(0)


def batch_distances(batch: dict[str, Any], rows: Sequence[int]) -> NDArray[np.float32]:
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


class ZoneControl:
    """The zone part of :class:`~kgnav.systems.azhp.agent.AZHPAgent`."""

    model: AZHPModel
    cfg: AZHPConfig
    device: torch.device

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
        re-partitions when the teacher's next node leaves the zone, in either of two senses:

        - it already belongs to another zone of the last partition (the authors' ``is_train`` rule);
        - on the fresh partition it lies in another zone than the node the agent stands on.

        The second is our reading of "teacher forcing of the high level": the authors' rule alone almost
        never fires, since nodes seen after a partition join the current zone (theirs and ours), so after
        the first, one-zone partition the teacher's next node is always "in the zone" and imitation never
        shows GZS a re-zone step. The second fires where the teacher crosses a zone boundary.
        """
        graphs, current, selectable = batch["graphs"], batch["current"], batch["selectable_np"]
        b, n = len(graphs), batch["n"]
        forced: list[int | None] = [None] * b
        parts = self.cfg.parts
        if not parts["zones"]:
            return batch["selectable"], forced
        imitating = learn and mode != "sample"
        rows = torch.arange(b, device=self.device)
        if self.model.ssm is not None:
            switch_logit = self.model.ssm.logit(sentence, h[rows, current])
        else:  # fixed-step switching: no switch score
            switch_logit = torch.full((b,), float("-inf"), device=self.device)
        switch_prob = torch.sigmoid(switch_logit).tolist()
        labels = teacher.tolist()
        fresh = self._partition(batch, h, sentence, list(range(b)), learn=True) if learn else None
        if fresh is not None:
            step.fresh = fresh
            self._auxiliary_labels(batch, fresh, step, labels, switch_logit, aux)
        crossing = self._teacher_crossings(batch, fresh, labels) if imitating and fresh is not None else [False] * b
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
                elif crossing[r] or (
                    imitating and 0 <= t < len(nodes) and ep.assignment[nodes[t]] not in (-1, ep.zone_id)
                ):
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

    @staticmethod
    def _teacher_crossings(batch: dict[str, Any], fresh: ZoneProposal, labels: list[int]) -> list[bool]:
        """Per row: on the fresh partition, the teacher's next node lies in another zone than the agent's node."""
        assign, current = fresh.assign.cpu().numpy(), batch["current_np"]
        out = []
        for j, r in enumerate(fresh.rows):
            t, k = labels[r], len(batch["graphs"][r][2])
            out.append(t != IGNORE and t < k and int(assign[j, t]) != int(assign[j, int(current[r])]))
        return out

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
        dist_np = batch_distances(batch, rows)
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
            assert self.model.szp is not None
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
                if self.model.gzs is None:
                    logp = logp + self._centre_loglik(part.phi, hc, ms)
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
        if self.model.gzs is not None:
            scores = self.model.gzs(sentence.index_select(0, index), zones, valid)
        else:  # heuristic: the zone whose mean feature is closest to the instruction's
            scores = (
                F.cosine_similarity(zones, sentence.index_select(0, index)[:, None, :], dim=-1)
                .detach()
                .masked_fill(~valid, -2.0)
            )
        return ZoneProposal(rows, centres, assign, scores, valid, zp)

    @staticmethod
    def _centre_loglik(phi: Tensor, centres: Tensor, mask: Tensor) -> Tensor:
        """Per node, log P(its eq. 11 centre-ness) under φ: log φ_i at the eq. 11 centres, log(1 − φ_i) elsewhere.

        Our reading for variant #3 (learned SZP, heuristic selection): φ (eq. 7) picks the zone centres by
        top-k, which carries no gradient, and in full AZHP it learns through the centre features that GZS
        reads (the authors' ``x[perm] * fitness[perm]``); with a heuristic selector nothing reads it, so its
        W_1-W_3 would stay at their initial values. Here L_zp's labels teach it too: the eq. 11 partition's
        centres are the nodes φ should rank first.
        """
        is_centre = torch.zeros(phi.shape, dtype=torch.bool, device=phi.device)
        rows, cols = torch.nonzero(centres >= 0, as_tuple=True)
        is_centre[rows, centres[rows, cols]] = True
        p = phi.masked_fill(~mask, 0.5).clamp(1e-6, 1 - 1e-6)
        return torch.where(is_centre, torch.log(p), torch.log1p(-p))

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
            if self.cfg.parts["switch"] == "ssm" and counts[j] > 1:  # one zone: "keep" is the only answer
                ssm_rows.append(r)
                ssm_labels.append(float(predicted[j] != zone))  # keep ⇔ selected zone holds it
        # GZS's scores are −inf at the invalid zones: a full row's cross-entropy is that over the valid zones
        step.zs.extend(zip(batch_rows(part.scores, zs_rows), zs_labels, strict=True))
        step.ssm.extend(zip(batch_rows(switch_logit, ssm_rows), ssm_labels, strict=True))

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
        assert self.model.value_high is not None  # every variant with zones has the high-level critic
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
