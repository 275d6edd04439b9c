"""The AZHP agent: the explored map G_t as tensors, high-level zone actions, low-level steps, stop and ground.

Each step: G_t (visited and frontier nodes of the observation; a frontier node's label feature is the
mean embedding of the labels reported for it from the viewpoints it was seen from, as DUET averages
views) goes through the cross-modal navigator; when a new sub-goal is due (first step, the SSM score
≥ THR_S, or every ``switch_every`` steps for the fixed switcher, or an exhausted zone) the agent
partitions G_t into N_z zones (learned SZP or eq. 11), selects one (GZS or a heuristic), moves to its
centre (AZHP Sec. 3.3); otherwise it picks a node of the current zone (eq. 9), which newly seen nodes
join. Stopping grounds the target among the visible objects. Moves to a chosen node follow the
environment's shortest path over G_t.

With ``learn`` given, the agent also collects the losses of AZHP eq. 15 and the quantities of the
hierarchical TD actor-critic (eqs. 1-4), reading the teacher's signals from ``info["teacher"]`` (the
``teacher`` wrapper); like every agent it holds no environment, only the episode's
:class:`~kgnav.contract.TaskSpec`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from kgnav.contract import Requirements, TaskSpec, TeacherSignal, Vocabulary
from kgnav.nn.azhp import AZHPConfig, AZHPModel
from kgnav.nn.checkpoint import load_model
from kgnav.nn.szp import centre_probs
from kgnav.nn.zones import heuristic_partition, zone_number
from kgnav.text import HashingEncoder

from .base import ExploredMap, Obs, Planner


@dataclass
class Learn:
    """What a training episode collects.

    Attributes:
        aux: Whether the auxiliary zone losses are on (first curriculum phase).
        sample: Sample actions from the policies (RL phase) instead of taking the arg-max.
        teacher_forcing: Probability of taking the teacher's action instead (imitation phase).
        losses: Imitation / auxiliary loss terms, by name.
        steps: Per-step RL records (log π^L, v^L, and at sub-goal decisions log π^H, v^H).
    """

    aux: bool = True
    sample: bool = False
    teacher_forcing: float = 0.0
    losses: dict[str, list[Tensor]] = field(default_factory=dict)
    steps: list[dict[str, Any]] = field(default_factory=list)

    def add(self, name: str, value: Tensor) -> None:
        """Collect one loss term."""
        self.losses.setdefault(name, []).append(value)


@dataclass
class _Graph:
    nodes: np.ndarray  # node indices of G_t
    pos_of: dict[int, int]
    feats: Tensor  # (1, N, F)
    dist: Tensor  # (1, N, N)
    current: int  # position of the current node


class AZHPAgent:
    """Runs an :class:`AZHPModel` on the tasks of one vocabulary; see the module docstring."""

    def __init__(self, model: AZHPModel, vocabulary: Vocabulary) -> None:
        self.model, self.cfg, self.vocabulary = model, model.config, vocabulary
        self.encoder = HashingEncoder(dim=self.cfg.text_dim)
        labels = list(vocabulary.labels)
        table = self.encoder.encode_labels(labels) if labels else np.zeros((1, self.cfg.text_dim))
        self.labels = torch.tensor(np.asarray(table), dtype=torch.float32)

    # ------------------------------------------------------------------ episode state
    def reset(self, task: TaskSpec, obs: Obs) -> None:
        """Start an episode: encode the instruction, forget the map and the zone."""
        self.task = task
        tokens, vectors = self.encoder.encode_tokens(obs["instruction"])
        if not tokens:
            vectors = np.zeros((1, self.cfg.text_dim), np.float32)
        t = torch.tensor(vectors, dtype=torch.float32)[None]
        self.tokens, self.sentence = self.model.encode_instruction(t, torch.ones(t.shape[:2], dtype=torch.bool))
        # how well each label matches the instruction: max cosine to any token (unit vectors)
        self.label_match = (self.labels @ t[0].T).max(dim=1).values.clamp(min=0)
        self.token_mask = torch.ones(self.tokens.shape[:2], dtype=torch.bool)
        self.map = ExploredMap(task.node_actions, len(task.vocabulary.labels))
        self.visit_order: list[int] = []
        self.zone: set[int] | None = None
        self.zone_core: set[int] = set()
        self.zone_steps = 0
        self.zones_history: list[dict[int, int]] = []  # node -> zone at each partition (for pictures)
        self.partition_steps: list[int] = []  # trajectory length when each partition was made
        self._known: set[int] = set()
        self._last_labels = np.asarray(obs["labels"])
        self._target_slot: int | None = None

    def _graph(self, obs: Obs) -> _Graph:
        node = int(obs["node"])
        if node not in self.visit_order:
            self.visit_order.append(node)
        nodes = np.flatnonzero(obs["visited"] | obs["frontier"])
        seen = torch.from_numpy(self.map.seen[nodes].astype(np.float32))
        counts = seen.sum(1, keepdim=True)
        label_feat = seen @ self.labels / counts.clamp(min=1)
        match = seen * self.label_match
        best, mean = match.max(1).values, match.sum(1) / counts[:, 0].clamp(min=1)
        rel = (self.map.pos[nodes] - self.map.pos[node]) / 10.0
        order = {n: k for k, n in enumerate(self.visit_order)}
        extra = np.column_stack([
            obs["visited"][nodes], obs["frontier"][nodes], nodes == node, rel, np.linalg.norm(rel, axis=1),
            [(order[n] + 1) / 15.0 if n in order else 0.0 for n in nodes.tolist()], counts.numpy()[:, 0] / 10.0,
            best.numpy(), mean.numpy(),
        ]).astype(np.float32)  # fmt: skip
        feats = torch.cat([label_feat, torch.from_numpy(extra)], dim=1)[None]
        xyz = torch.from_numpy(self.map.pos[nodes]).float()
        dist = torch.cdist(xyz, xyz)[None]
        pos_of = {int(n): k for k, n in enumerate(nodes.tolist())}
        return _Graph(nodes, pos_of, feats, dist, pos_of[node])

    # ------------------------------------------------------------------ acting
    def act(self, obs: Obs, info: dict[str, Any], learn: Learn | None = None) -> int:
        """The next environment action (and, when learning, the step's losses from ``info["teacher"]``)."""
        self.hops = int(info.get("hops", 0))
        self.signal: TeacherSignal | None = info.get("teacher") if learn is not None else None
        if learn is not None and self.signal is None:
            from kgnav.errors import IncompatibleAgent

            raise IncompatibleAgent("azhp (training)", self.task.kind, ["info['teacher'] (the 'teacher' wrapper)"])
        self._observe(obs, learning=learn is not None)
        self.map.update(obs)
        g = self._graph(obs)
        n = len(g.nodes)
        mask = torch.ones(1, n, dtype=torch.bool)
        h = self.model.encode_nodes(g.feats, mask, self.tokens, self.token_mask)
        explored = torch.ones(1, n, dtype=torch.bool)
        explored[0, g.current] = False
        teacher = self._teacher(g) if learn is not None else None
        record: dict[str, Any] = {}
        parts = self.cfg.parts
        if parts["zones"]:
            if self.zone is not None:
                self.zone.update(int(v) for v in g.nodes.tolist() if int(v) not in self._known)
            switch_logit = self.model.ssm.logit(self.sentence, h[:, g.current])
            if learn is not None and parts["switch"] == "ssm" and self.zone is not None and teacher is not None:
                members = self.zone_core if self.cfg.ssm_label == "core" else self.zone
                outside = float(teacher < n and int(g.nodes[teacher]) not in members)
                learn.add("ssm", F.binary_cross_entropy_with_logits(switch_logit, torch.tensor([outside])))
            if self._switch(g, switch_logit):
                centre = self._new_subgoal(g, h, mask, learn, teacher, record)
                if self.cfg.move_to_centre and centre != g.current:
                    self._known = set(int(v) for v in g.nodes.tolist())
                    return self._finish(g, h, mask, explored, learn, teacher, record, forced=centre)
            allowed = torch.tensor([[int(v) in (self.zone or set()) for v in g.nodes.tolist()]]) & explored
            if not allowed.any():
                allowed = explored
                self.zone_steps = self.cfg.switch_every  # the zone is exhausted: switch next time
        else:
            allowed = explored
        self._known = set(int(v) for v in g.nodes.tolist())
        return self._finish(g, h, mask, allowed, learn, teacher, record)

    def _finish(self, g: _Graph, h: Tensor, mask: Tensor, allowed: Tensor, learn: Learn | None,
                teacher: int | None, record: dict[str, Any], forced: int | None = None) -> int:  # fmt: skip
        n = len(g.nodes)
        current = torch.tensor([g.current])
        logits = self.model.navigator.logits(h, self.sentence, current, allowed)[0]
        if learn is not None and teacher is not None:
            explored = torch.ones(1, n, dtype=torch.bool)
            explored[0, g.current] = False
            full = self.model.navigator.logits(h, self.sentence, current, explored)[0]
            learn.add("nav", F.cross_entropy(full[None], torch.tensor([teacher])))
            heuristic = self._heuristic_label(g)
            learn.add("nav", F.cross_entropy(full[None], torch.tensor([heuristic])))
        if forced is not None:
            choice = forced
        elif (
            learn is not None
            and teacher is not None
            and learn.teacher_forcing > 0
            and (float(torch.rand(())) < learn.teacher_forcing)
        ):
            choice = teacher
        elif learn is not None and learn.sample:
            choice = int(torch.distributions.Categorical(logits=logits).sample())  # type: ignore[no-untyped-call]
        else:
            choice = int(logits.argmax())
        self.zone_steps += 1
        if learn is not None:
            record["logp"] = torch.log_softmax(logits, 0)[choice] if forced is None else None
            record["value"] = self.model.value(self.model.value_low, h, mask, self.sentence)[0]
            learn.steps.append(record)
        if choice < n:
            return int(g.nodes[choice])
        return self._stop(learn)

    def _stop(self, learn: Learn | None) -> int:
        obs_labels = self._last_labels
        valid = obs_labels >= 0
        if not valid.any():
            return self.task.stop_action
        emb = self.labels[torch.from_numpy(np.maximum(obs_labels, 0))][None]
        scores = self.model.object_scores(emb, self.sentence, torch.from_numpy(valid)[None])[0]
        if learn is not None and self._target_slot is not None:
            learn.add("og", F.cross_entropy(scores[None], torch.tensor([self._target_slot])))
        return self.task.stop_naming(int(scores.argmax()))

    def _switch(self, g: _Graph, switch_logit: Tensor) -> bool:
        if self.zone is None:
            return True
        if self.cfg.parts["switch"] == "ssm":
            return bool(torch.sigmoid(switch_logit) >= self.cfg.thr_s) or self.zone_steps >= 4 * self.cfg.switch_every
        return self.zone_steps >= self.cfg.switch_every

    def _new_subgoal(self, g: _Graph, h: Tensor, mask: Tensor, learn: Learn | None, teacher: int | None,
                     record: dict[str, Any]) -> int:  # fmt: skip
        """High-level action: partition G_t, select a zone; returns the selected zone's centre (position)."""
        n_z = zone_number(len(self.visit_order), self.cfg.ratio)
        visit_positions = [g.pos_of[v] for v in self.visit_order if v in g.pos_of]
        dist_np = g.dist[0].numpy()
        heur_centres, heur_labels = heuristic_partition(dist_np, visit_positions, n_z)
        if self.cfg.parts["partition"] == "learned":
            part = self.model.szp(h, g.dist, mask, torch.tensor([n_z]))
            centres = part.centres[0][part.centres[0] >= 0]
            assign = part.assign[0]
            zone_feats = part.zones[0, centres]
            if learn is not None and learn.aux:  # L_zp (eq. 12) on the eq. 11 labels
                probs, _ = centre_probs(part.scores, torch.from_numpy(heur_centres)[None], g.dist)
                nll = -torch.log(
                    probs[0, torch.arange(len(heur_labels)), torch.from_numpy(heur_labels)].clamp(min=1e-8)
                )
                learn.add("zp", nll.mean())
        else:
            centres = torch.from_numpy(heur_centres)
            assign = torch.from_numpy(heur_labels)
            zone_feats = torch.stack([h[0, assign == k].mean(0) for k in range(len(centres))])
        valid = torch.ones(1, len(centres), dtype=torch.bool)
        if self.cfg.parts["select"] == "learned":
            scores = self.model.gzs(self.sentence, zone_feats[None], valid)[0]
        else:  # heuristic: the zone whose mean feature is closest to the instruction's
            scores = F.cosine_similarity(zone_feats, self.sentence, dim=-1).detach()
        if learn is not None and learn.sample and self.cfg.parts["select"] == "learned":
            k = int(torch.distributions.Categorical(logits=scores).sample())  # type: ignore[no-untyped-call]
        else:
            k = int(scores.argmax())
        if learn is not None:
            if self.cfg.parts["select"] == "learned":
                record["logp_high"] = torch.log_softmax(scores, 0)[k]
                if learn.aux and teacher is not None and teacher < len(g.nodes):  # L_zs (eq. 13)
                    label = int(assign[teacher])
                    if label < len(centres):
                        learn.add("zs", F.cross_entropy(scores[None], torch.tensor([label])))
            record["value_high"] = self.model.value(self.model.value_high, h, mask, self.sentence)[0]
        self.zone = {int(g.nodes[j]) for j in torch.nonzero(assign == k).flatten().tolist()}
        self.zone_core = set(self.zone)
        self.zone_steps = 0
        self.zones_history.append({int(v): int(a) for v, a in zip(g.nodes.tolist(), assign.tolist(), strict=True)})
        self.partition_steps.append(self.hops + 1)
        return int(centres[k])

    # ------------------------------------------------------------------ labels from the teacher
    def _teacher(self, g: _Graph) -> int:
        """The R2R teacher's action as a position in G_t (``len(nodes)`` = stop)."""
        assert self.signal is not None
        a = self.signal.action
        return g.pos_of.get(a, len(g.nodes)) if a < self.task.stop_action else len(g.nodes)

    def _heuristic_label(self, g: _Graph) -> int:
        """ā^π (eq. 14): the explored node nearest the goal (stop when the agent is at a goal)."""
        assert self.signal is not None
        if self.signal.at_goal:
            return len(g.nodes)
        d = self.signal.goal_distance[g.nodes].copy()
        d[g.current] = np.inf
        return int(np.argmin(d))

    def _observe(self, obs: Obs, learning: bool) -> None:
        """Remember what the stop-and-ground step needs; when learning, where the target's slot is."""
        self._last_labels = np.asarray(obs["labels"])
        self._target_slot = None
        signal = self.signal
        if learning and signal is not None and signal.at_goal and signal.stop > self.task.stop_action:
            self._target_slot = signal.stop - self.task.stop_action - 1


class AZHPPlanner(Planner):
    """An AZHP checkpoint behind the planner protocol (``kgnav run --planner azhp --checkpoint FILE``).

    Args:
        checkpoint: A file written by ``kgnav train azhp``.
    """

    name = "azhp"
    needs = Requirements(graph=True)

    def __init__(self, checkpoint: str | Path) -> None:
        self.model = load_model(checkpoint)
        self.model.eval()
        torch.set_num_threads(1)

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Start an episode."""
        super().reset(task, observation, info, seed=seed)
        agent: AZHPAgent | None = getattr(self, "agent", None)
        if agent is None or agent.vocabulary != task.vocabulary:
            self.agent = AZHPAgent(self.model, task.vocabulary)
        with torch.no_grad():
            self.agent.reset(task, observation)

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The arg-max action of both levels."""
        with torch.no_grad():
            return self.agent.act(observation, info)


__all__ = ["AZHPAgent", "AZHPConfig", "AZHPPlanner", "Learn"]
