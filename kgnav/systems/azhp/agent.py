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
eq. 15 and of the hierarchical TD actor-critic (eqs. 1-4) — which :mod:`kgnav.systems.azhp.learner` turns into losses.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from kgnav.contract import Requirements, TaskSpec, Vocabulary, require
from kgnav.errors import IncompatibleAgent
from kgnav.graph.explored import ExploredMaps, SlotArrays
from kgnav.planners.base import Obs, Planner
from kgnav.systems.azhp.batch import ExploredBatching
from kgnav.systems.azhp.control import ZoneControl, batch_rows
from kgnav.systems.azhp.instructions import EncodedGroup, InstructionEncoding
from kgnav.systems.azhp.model import NODE_EXTRA, AZHPConfig, AZHPModel, load_model
from kgnav.systems.azhp.state import IGNORE, AZHPStep, EpisodeMemory, Mode
from kgnav.text import HashingEncoder


class AZHPAgent(ExploredBatching, InstructionEncoding, ZoneControl):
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
        self._graph: EncodedGroup | None = None  # with gradients: the episodes' instructions encoded together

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

    def episode(self, slot: int = 0) -> EpisodeMemory:
        """The memory of the episode in ``slot`` (zones over time, for pictures and tests)."""
        return self.episodes[slot]

    def observe(self, obs: Obs, info: dict[str, Any], slot: int = 0) -> None:
        """Read an observation into the slot's memory without deciding (a teacher-forced prefix)."""
        ep = self._visit(self.episodes[slot], obs, info)
        if ep.map.update(obs):
            self._read_labels(ep)

    # ------------------------------------------------------------------ the batch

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
        step.og.extend(zip(batch_rows(scores, og_rows), og_labels, strict=True))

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


__all__ = ["IGNORE", "PLANNER", "AZHPAgent", "AZHPConfig", "AZHPPlanner", "AZHPStep", "Mode"]


PLANNER = AZHPPlanner
"""The planner ``kgnav run --planner azhp`` builds (the registry finds it here by name)."""
