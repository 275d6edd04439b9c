"""Greedy frontier exploration: an unvisited neighbour if there is one, else the nearest frontier node.

It stops as soon as the instruction's target label is visible (naming that object) and steps
towards a neighbour from which it is visible. On the continuous ``objectnav`` env it is the map-building
explorer of :mod:`kgnav.planners.continuous_frontier`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.contract import TaskSpec, Vocabulary

from .base import ExploredMap, InstructionParser, Obs, Planner, stop_with


def unvisited_neighbours(obs: Obs) -> list[int]:
    """The navigable neighbours not yet visited (frontier nodes next to the agent), in listed order."""
    frontier = obs["frontier"]
    local = []
    for v in obs["neighbours"].tolist():
        if v < 0:  # pads come last
            break
        if frontier[v]:
            local.append(v)
    return local


class FrontierPlanner(Planner):
    """Greedy exploration; see the module docstring."""

    name = "frontier"
    continuous = True  # also explores the continuous objectnav env (subclasses reading graphs turn it off)
    remembers_labels = False  # greedy exploration reads only the current observation's labels
    remembers_rooms = False

    def __init__(self) -> None:
        self._parsers: dict[Vocabulary, InstructionParser] = {}
        self.explorer: Any = None

    def parser(self, vocabulary: Vocabulary) -> InstructionParser:
        """The instruction parser for a vocabulary (built once per environment's vocabulary)."""
        if vocabulary not in self._parsers:
            self._parsers[vocabulary] = InstructionParser(vocabulary.labels, self.rooms(vocabulary))
        return self._parsers[vocabulary]

    def rooms(self, vocabulary: Vocabulary) -> list[str]:
        """Room types the instructions may mention."""
        return list(vocabulary.rooms)

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Forget the last episode; read the instruction's target and room."""
        self.explorer = None
        if task.kind == "objectnav" and self.continuous:
            from .continuous_frontier import ContinuousFrontier

            self.task, self.rng = task, np.random.default_rng(seed)
            self.explorer = ContinuousFrontier(task, relatedness=self.goal_relatedness(task))
            self.explorer.begin(observation)
            return
        super().reset(task, observation, info, seed=seed)
        self.map = ExploredMap(
            task.node_actions, len(task.vocabulary.labels), labels=self.remembers_labels, rooms=self.remembers_rooms
        )
        self.targets, self.room_cues = self.parser(task.vocabulary).parse(observation["instruction"])
        self.targets = self.targets[:1]

    def goal_relatedness(self, task: TaskSpec) -> NDArray[np.float64] | None:
        """Hook: on ``objectnav``, each label's score for each goal category (``None``: plain frontiers)."""
        return None

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """Approach or stop at a visible target, else explore."""
        if self.explorer is not None:
            return int(self.explorer.act(observation))
        if self.map.update(observation):
            self.read(observation)
        closer = self._closer(observation)
        if closer is not None:
            return closer
        stop = stop_with(self.task, observation, self.targets) if self.may_stop(observation) else None
        if stop is not None:
            return stop
        toward = self._toward_target(observation)
        if toward is not None:
            return toward
        return self.explore(observation)

    def read(self, obs: Obs) -> None:
        """Hook: an observation of a node seen for the first time (after the map has read it)."""

    def explore(self, obs: Obs) -> int:
        """An unvisited neighbour (the nearest of several), else the nearest frontier node, else stop."""
        local = unvisited_neighbours(obs)
        if len(local) == 1:
            return local[0]
        if local:
            return self.map.nearest(int(obs["node"]), local)
        frontier = np.flatnonzero(obs["frontier"])
        return self.choose(obs, frontier) if frontier.size else self.task.stop_action

    def _closer(self, obs: Obs) -> int | None:
        """Step to a neighbour that sees the target at least 0.5 m closer than here.

        Only where success is a radius around the object (ASKNAV) rather than seeing it.
        """
        if self.task.success == "view" or not self.targets:
            return None
        t = self.targets[0]
        here = obs["label_distances"][obs["labels"] == t]
        if here.size == 0 or here.min() < 0:
            return None
        there = np.where(obs["neighbour_labels"] == t, obs["neighbour_label_distances"], np.inf).min(axis=1)
        there[obs["neighbours"] < 0] = np.inf
        if self.allowed(obs) is not True:
            there[~np.asarray(self.allowed(obs))] = np.inf
        j = int(np.argmin(there))
        return int(obs["neighbours"][j]) if there[j] >= 0 and there[j] < here.min() - 0.5 else None

    def may_stop(self, obs: Obs) -> bool:
        """Whether stopping here is allowed when the target is visible (always, for greedy exploration)."""
        return True

    def _toward_target(self, obs: Obs) -> int | None:
        if not self.targets:
            return None
        seen = obs["neighbour_labels"]
        hit = seen == self.targets[0]
        if not np.count_nonzero(hit):
            return None
        rows = np.flatnonzero(hit) // seen.shape[1]  # neighbours that see it, in order
        allowed = self.allowed(obs)
        if allowed is not True:
            rows = rows[np.asarray(allowed)[rows]]
        return int(obs["neighbours"][rows[0]]) if rows.size else None

    def allowed(self, obs: Obs) -> NDArray[np.bool_] | bool:
        """Which neighbours may be stepped to for a target seen there (all, for greedy exploration)."""
        return True

    def choose(self, obs: Obs, frontier: NDArray[np.int64]) -> int:
        """The frontier node to go to when no neighbour is unexplored: the nearest."""
        return self.map.nearest(int(obs["node"]), frontier)
