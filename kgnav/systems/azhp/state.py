"""What the AZHP agent keeps per episode, and the typed record of one batched decision.

:class:`EpisodeMemory` is one slot's explored map with per-node label sums, the visit order and the
current zone; :class:`AZHPStep` is what a decision hands the trainer (:mod:`kgnav.systems.azhp.learner`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from kgnav.contract import TaskSpec, TeacherSignal
from kgnav.graph.explored import SlotArrays
from kgnav.planners.base import ExploredMap
from kgnav.systems.azhp.model import NODE_EXTRA

__all__ = ["IGNORE", "AZHPStep", "EpisodeMemory", "Mode"]

Mode = Literal["argmax", "sample", "teacher"]
"""How a decision picks its action: the argmax, a sample, or the teacher's (teacher forcing)."""
IGNORE = -100
"""Label of a row that has no target for a loss (``F.cross_entropy``'s ``ignore_index``)."""


@dataclass
class AZHPStep:
    """What one batched decision produced, for the losses (see :mod:`kgnav.systems.azhp.learner`).

    Rows follow ``slots`` (the episodes that decided). Node positions index each episode's G_t; the stop
    action is column ``N`` of the padded ``(b, N + 1)`` logits.

    Attributes:
        slots: Episode slots that decided, one row each.
        logits: ``(b, N + 1)`` scores over the allowed nodes and stop (the policy that acted).
        full: ``(b, N + 1)`` scores over every explored node and stop (imitation targets them).
        choice: ``(b,)`` the position acted on (``IGNORE`` for a forced move to a zone centre).
        teacher: ``(b,)`` the teacher's action as a position (``IGNORE`` without a teacher).
        heuristic: ``(b,)`` ā^π (eq. 14): the explored node nearest the goal, or stop at a goal.
        value: ``(b,)`` v^L.
        high: Rows that made a high-level decision (a new partition and zone).
        logp_high: ``(len(high),)`` log π^H of the selected zone (learned GZS only, else empty).
        value_high: ``(len(high),)`` v^H.
        zp_logp: Per row with a learned SZP and at least two zones, on a fresh partition of G_t at every
            learning step: ``(N,)`` log P of each node's eq. 11 zone (L_zp, eq. 12 sums over t).
        zs: Per row with a learned GZS, at least two zones and a teacher's node, on the same fresh partition:
            ``(K,)`` zone scores (−inf at invalid zones) and the teacher node's zone (L_zs, eq. 13).
        ssm: ``(logit, label)`` per row with a teacher's node (SSM variants): label 1 (switch) unless the zone
            selected on the fresh partition holds the teacher's node (the authors' ``zone_judge_label``).
        og: ``(scores, slot)`` of the grounding head where the target is visible at a goal (L_og).
        fresh: The fresh partition of every row while learning (a ``ZoneProposal``; ``None`` otherwise).
    """

    slots: list[int]
    logits: Tensor
    full: Tensor
    choice: Tensor
    teacher: Tensor
    heuristic: Tensor
    value: Tensor
    high: list[int] = field(default_factory=list)
    logp_high: list[Tensor] = field(default_factory=list)
    value_high: list[Tensor] = field(default_factory=list)
    zp_logp: list[Tensor] = field(default_factory=list)
    zs: list[tuple[Tensor, int]] = field(default_factory=list)
    ssm: list[tuple[Tensor, float]] = field(default_factory=list)
    og: list[tuple[Tensor, int]] = field(default_factory=list)
    fresh: Any = None
    _log_probs: Tensor | None = None

    def log_probs(self) -> Tensor:
        """``(b, N + 1)`` log π^L of the acting policy (computed once)."""
        if self._log_probs is None:
            self._log_probs = torch.log_softmax(self.logits, dim=1)
        return self._log_probs


class EpisodeMemory:
    """One slot's memory: the explored map, per-node label sums, visit order, the current zone.

    ``explored`` and ``arrays``: the slot's views in an agent's shared
    :class:`~kgnav.graph.explored.ExploredMaps` and :class:`~kgnav.graph.explored.SlotArrays` (``emb``,
    ``count``, ``best``, ``match``, ``feat``); without them the memory owns its arrays.
    """

    def __init__(
        self,
        task: TaskSpec,
        tokens: Tensor,
        label_match: NDArray[np.float32],
        text_dim: int,
        *,
        explored: ExploredMap | None = None,
        arrays: tuple[SlotArrays, int] | None = None,
    ) -> None:
        n = task.node_actions
        self.task, self.tokens, self.label_match = task, tokens, label_match
        self.map = ExploredMap(n, len(task.vocabulary.labels)) if explored is None else explored
        self.emb: NDArray[np.float32]  # sum of the embeddings of the labels seen at each node
        self.count: NDArray[np.float32]
        self.best: NDArray[np.float32]  # best and summed instruction match of those labels
        self.match: NDArray[np.float32]
        # each node's input row as far as it does not depend on where the agent stands (the label mean, visit
        # order, label count and instruction match), kept current as labels are read and nodes visited
        self.feat: NDArray[np.float32]
        if arrays is None:
            self.emb, self.feat = np.zeros((n, text_dim), np.float32), np.zeros((n, text_dim + NODE_EXTRA), np.float32)
            self.count, self.best, self.match = (np.zeros(n, np.float32) for _ in range(3))
        else:
            arrays[0].start(arrays[1], n, self)
        self.visit_order: list[int] = []
        self.order = np.zeros(n, np.float32)  # (position in the visit order + 1) / 15, 0 if unvisited
        self.zone_mask: NDArray[np.bool_] | None = None  # the current zone (None before the first partition)
        self.zone_id = -1  # its index in the last partition
        self.assignment = np.full(n, -1, np.int64)  # each node's zone in the last partition (-1: seen since)
        self.known_mask = np.zeros(n, bool)  # the nodes of G_t at the last decision
        self.zone_steps = 0
        self.zones_history: list[dict[int, int]] = []  # node -> zone at each partition (for pictures)
        self.partition_steps: list[int] = []  # trajectory length when each partition was made
        self.labels = np.zeros(0, np.int64)
        self.signal: TeacherSignal | None = None
        self.hops = 0
        self.stats = {
            "decisions": 0,
            "partitions": 0,
            "zones": 0,
            "ssm_switches": 0,
            "cap_switches": 0,
            "exhausted_switches": 0,
            "teacher_switches": 0,
            "centre_moves": 0,
        }

    def diagnostics(self) -> dict[str, float]:
        """Per-episode zone diagnostics: partitions, zones per partition, why it switched, centre moves."""
        s, parts = self.stats, max(self.stats["partitions"], 1)
        decisions = max(s["decisions"], 1)
        return {
            "partitions": float(s["partitions"]),
            "zones_per_partition": s["zones"] / parts,
            "ssm_switch_rate": s["ssm_switches"] / decisions,
            "cap_switches": float(s["cap_switches"]),
            "exhausted_switches": float(s["exhausted_switches"]),
            "teacher_switches": float(s["teacher_switches"]),
            "non_navigation_share": s["centre_moves"] / decisions,
        }

    @property
    def zone(self) -> set[int] | None:
        """The current zone's nodes (None before the first partition)."""
        return None if self.zone_mask is None else set(np.flatnonzero(self.zone_mask).tolist())
