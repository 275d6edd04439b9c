"""Knowledge-guided frontier exploration: frontier nodes scored by what was seen near them and by room priors.

For the instruction's target t and room cue R (if any), a frontier node f in room r_f scores

    score(f) = max_{l seen at f} [ 1{l = t} + Σ_r P(r | l) P(r | t) / max_r P(r | t) + w_R · P(R | l) ]
               + w_room · [ P(r_f | t) / max_r P(r | t) + 1{r_f = R} + A_R(r_f, R) / max A_R(·, R) ]
               − c · d(f)

with P(room | object) from the knowledge store's location facts (``object_room_prior``), A_R the
room-to-room prior from its ``ConnectedTo`` facts, d(f) the straight-line distance from the agent in
metres and c a travel cost. The room term applies where viewpoints carry room labels (houses). Labels
the store does not know are looked up by their last word ("kitchen counter" -> "counter"); unknown
labels carry no evidence.

On the continuous ``objectnav`` env it is the map-building frontier explorer
(:class:`~kgnav.planners.continuous_frontier.ContinuousFrontier`) led by the same evidence: a label l scores
Σ_r P(r | l) P(r | g) / max_r P(r | g) for goal category g (the mean of P(r | c) over the classes c that
count as g), and frontier cells within 2 m of an observed object scoring at least 0.5 are explored first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.contract import TaskSpec, Vocabulary
from kgnav.envs.house import room_adjacency
from kgnav.knowledge import KnowledgeGraph, default_knowledge
from kgnav.knowledge.priors import object_room_prior

from .base import Obs, neighbour_count
from .frontier import FrontierPlanner

F = NDArray[np.float64]


class LabelRoomPrior:
    """P(room | label) for an environment's label vocabulary, and A_R over its rooms, from a knowledge graph."""

    def __init__(self, kg: KnowledgeGraph, labels: list[str], env_rooms: list[str]) -> None:
        prior = object_room_prior(kg, alpha=0.0)
        self.rooms = prior.rooms
        p = prior.p_room_given_object
        index = {o: i for i, o in enumerate(prior.objects)}
        # one row per label, at least one (an all-zero row where the vocabulary is empty, as on R2R)
        self.table: F = np.zeros((max(1, len(labels)), len(self.rooms)))
        self.known = np.zeros(len(self.table), dtype=bool)
        for k, lab in enumerate(labels):
            i = index.get(lab, index.get(lab.split()[-1]) if lab.split() else None)
            if i is not None and p[i].sum() > 0:
                self.table[k], self.known[k] = p[i], True
        # the environment's room ids -> columns of the table (-1: a room the store does not know)
        self.env_rooms = np.array([self.rooms.index(r) if r in self.rooms else -1 for r in env_rooms], np.int64)
        self.adjacency: F = room_adjacency(kg, self.rooms)


class KnowledgePlanner(FrontierPlanner):
    """Frontier exploration ranked by knowledge; see the module docstring.

    Args:
        kg: Knowledge graph (the shipped household knowledge by default).
        room_weight: w_R, weight of the instruction's room cue on labels.
        room_prior_weight: w_room, weight of the frontier node's own room.
        travel_cost: c, score lost per metre to the frontier node.
    """

    name = "knowledge"
    remembers_labels = False  # what it needs of the labels is kept in label_score
    remembers_rooms = True

    def __init__(
        self,
        kg: KnowledgeGraph | None = None,
        room_weight: float = 1.0,
        room_prior_weight: float = 1.0,
        travel_cost: float = 0.03,
    ) -> None:
        super().__init__()
        self.kg = kg
        self.room_weight, self.room_prior_weight, self.travel_cost = room_weight, room_prior_weight, travel_cost
        self._priors: dict[Vocabulary, LabelRoomPrior] = {}

    def prior(self, vocabulary: Vocabulary) -> LabelRoomPrior:
        """The label-room tables for an environment's vocabulary (built once)."""
        if vocabulary not in self._priors:
            if self.kg is None:
                self.kg = default_knowledge()
            self._priors[vocabulary] = LabelRoomPrior(self.kg, list(vocabulary.labels), list(vocabulary.rooms))
        return self._priors[vocabulary]

    def rooms(self, vocabulary: Vocabulary) -> list[str]:
        """The knowledge store's room types."""
        return list(self.prior(vocabulary).rooms)

    def goal_relatedness(self, task: TaskSpec) -> NDArray[np.float64]:
        """On ``objectnav``: each label's room-prior score for each goal category (see the module docstring)."""
        from kgnav.goals import GOAL_CLASSES, GOALS

        prior = self.prior(task.vocabulary)
        labels = list(task.vocabulary.labels)
        out = np.zeros((len(GOALS), len(prior.table)))
        for g, name in enumerate(GOALS):
            rows = [labels.index(c) for c in GOAL_CLASSES[name] if c in labels and prior.known[labels.index(c)]]
            if rows:
                t = prior.table[rows].mean(axis=0)
                out[g] = prior.table @ t / max(float(t.max()), 1e-12)
        return out

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Read the instruction and precompute each label's and room's score for its target."""
        super().reset(task, observation, info, seed=seed)
        if self.explorer is not None:  # objectnav: the explorer holds the evidence
            return
        prior = self.prior(task.vocabulary)
        table = prior.table
        t = table[self.targets[0]] if self.targets and prior.known[self.targets[0]] else np.zeros(len(prior.rooms))
        self.relatedness: F = table @ t / max(float(t.max()), 1e-12)
        room_score = t / max(float(t.max()), 1e-12)
        cue = prior.rooms.index(self.room_cues[-1]) if self.room_cues and self.room_cues[-1] in prior.rooms else None
        if cue is not None:
            self.relatedness = self.relatedness + self.room_weight * table[:, cue]
            a = prior.adjacency[:, cue]
            room_score = room_score + a / a.max()
            room_score[cue] += 1.0
        if self.targets:
            self.relatedness[self.targets[0]] += 1.0
        self.cue_room = -1  # the environment's id of the instruction's room
        if cue is not None and cue in prior.env_rooms.tolist():
            self.cue_room = prior.env_rooms.tolist().index(cue)
        # score of each environment room id (last entry: unknown room)
        cols = prior.env_rooms
        self.room_score: F = np.append(np.where(cols >= 0, room_score[np.maximum(cols, 0)], 0.0), 0.0)
        # max over labels seen at each node of their relatedness (0 where none): kept as labels are read
        self.label_score: F = np.zeros(task.node_actions)

    def read(self, obs: Obs) -> None:
        """Raise the label score of this node and its neighbours by the labels seen there."""
        rel, best = self.relatedness, self.label_score
        labels = obs["labels"]
        own = labels[labels >= 0]
        node = int(obs["node"])
        if own.size:
            best[node] = max(best[node], rel[own].max())
        nbrs = obs["neighbours"]
        js = nbrs[: neighbour_count(nbrs)]
        rows = obs["neighbour_labels"][: js.size]
        r, c = np.nonzero(rows >= 0)
        if r.size:
            np.maximum.at(best, js[r], rel[rows[r, c]])

    def may_stop(self, obs: Obs) -> bool:
        """Not in a room other than the instruction's (where rooms are labelled)."""
        room = int(obs["room"][0])
        return self.cue_room < 0 or room < 0 or room == self.cue_room

    def allowed(self, obs: Obs) -> NDArray[np.bool_] | bool:
        """Neighbours in the instruction's room, or of unknown room."""
        if self.cue_room < 0:
            return True
        rooms = obs["neighbour_rooms"]
        allowed: NDArray[np.bool_] = (rooms < 0) | (rooms == self.cue_room)
        return allowed

    def explore(self, obs: Obs) -> int:
        """The best-scoring frontier node, or stop when nothing is left to explore."""
        frontier = np.flatnonzero(obs["frontier"])
        return self.choose(obs, frontier) if frontier.size else self.task.stop_action

    def choose(self, obs: Obs, frontier: NDArray[np.int64]) -> int:
        """The frontier node of highest score."""
        node = int(obs["node"])
        score = self.label_score[frontier]  # = (self.map.seen[frontier] * self.relatedness).max(axis=1)
        score += self.room_prior_weight * self.room_score[self.map.room[frontier]]
        distance = np.linalg.norm(self.map.pos[frontier] - self.map.pos[node], axis=1)
        return int(frontier[int(np.argmax(score - self.travel_cost * distance))])
