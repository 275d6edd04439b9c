"""Knowledge-guided frontier exploration: frontier nodes scored by what was seen near them.

For the instruction's target t and room cue R (if any), a frontier node f scores

    score(f) = max_{l seen at f} [ 1{l = t} + Σ_r P(r | l) P(r | t) / max_r P(r | t) + w_R · P(R | l) ] − c · d(f)

with P(room | object) from the knowledge store's location facts (``object_room_prior``), d(f) the
straight-line distance from the agent in metres and c a travel cost. Labels the store does not know
are looked up by their last word ("kitchen counter" -> "counter"); unknown labels carry no evidence.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.envs import GraphNavEnv
from kgnav.knowledge import KnowledgeGraph, default_knowledge
from kgnav.knowledge.priors import object_room_prior

from .base import Obs
from .frontier import FrontierPlanner

F = NDArray[np.float64]


class LabelRoomPrior:
    """P(room | label) for an environment's label vocabulary, from a knowledge graph."""

    def __init__(self, kg: KnowledgeGraph, labels: list[str]) -> None:
        prior = object_room_prior(kg, alpha=0.0)
        self.rooms = prior.rooms
        p = prior.p_room_given_object
        index = {o: i for i, o in enumerate(prior.objects)}
        self.table: F = np.zeros((len(labels), len(self.rooms)))
        self.known = np.zeros(len(labels), dtype=bool)
        for k, lab in enumerate(labels):
            i = index.get(lab, index.get(lab.split()[-1]) if lab.split() else None)
            if i is not None and p[i].sum() > 0:
                self.table[k], self.known[k] = p[i], True


class KnowledgePlanner(FrontierPlanner):
    """Frontier exploration ranked by knowledge; see the module docstring.

    Args:
        kg: Knowledge graph (the shipped household knowledge by default).
        room_weight: w_R, weight of the instruction's room cue.
        travel_cost: c, score lost per metre to the frontier node.
    """

    name = "knowledge"

    def __init__(self, kg: KnowledgeGraph | None = None, room_weight: float = 1.0, travel_cost: float = 0.03) -> None:
        super().__init__()
        self.kg = kg
        self.room_weight, self.travel_cost = room_weight, travel_cost
        self._priors: dict[int, LabelRoomPrior] = {}

    def prior(self, env: GraphNavEnv) -> LabelRoomPrior:
        """The label-room table for an environment's vocabulary (built once)."""
        key = id(env.tasks)
        if key not in self._priors:
            if self.kg is None:
                self.kg = default_knowledge()
            self._priors[key] = LabelRoomPrior(self.kg, list(env.tasks.labels))
        return self._priors[key]

    def rooms(self, env: GraphNavEnv) -> list[str]:
        return list(self.prior(env).rooms)

    def reset(self, env: GraphNavEnv, observation: Obs, info: dict[str, Any], seed: int | None = None) -> None:
        super().reset(env, observation, info, seed)
        prior = self.prior(env)
        table = prior.table
        if self.targets and prior.known[self.targets[0]]:
            t = table[self.targets[0]]
            self.relatedness: F = table @ t / max(float(t.max()), 1e-12)
        else:
            self.relatedness = np.zeros(table.shape[0])
        if self.room_cues:
            cue = prior.rooms.index(self.room_cues[-1]) if self.room_cues[-1] in prior.rooms else None
            if cue is not None:
                self.relatedness = self.relatedness + self.room_weight * table[:, cue]
        if self.targets:
            self.relatedness[self.targets[0]] += 1.0

    def choose(self, obs: Obs, frontier: NDArray[np.int64]) -> int:
        node = int(obs["node"])
        score = np.zeros(frontier.size)
        for k, f in enumerate(frontier.tolist()):
            seen = self.map.seen_labels.get(f)
            if seen:
                score[k] = float(self.relatedness[list(seen)].max())
        distance = np.linalg.norm(self.map.pos[frontier] - self.map.pos[node], axis=1)
        return int(frontier[int(np.argmax(score - self.travel_cost * distance))])
