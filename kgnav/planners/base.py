"""The planner protocol and what planners share: a memory of the explored map and instruction parsing.

A planner is anything with ``reset(env, observation, info, seed)`` and ``act(observation, info) -> int``;
learned policies follow the same protocol. Planners read observations only — positions of seen nodes
are dead-reckoned from the neighbour geometry — except the oracle, which asks the environment's teacher.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.envs import GraphNavEnv

Obs = dict[str, Any]


class Planner(ABC):
    """Decides actions from observations."""

    name = "planner"

    def reset(self, env: GraphNavEnv, observation: Obs, info: dict[str, Any], seed: int | None = None) -> None:
        """Start an episode (``env`` gives the action layout; only the oracle reads its state)."""
        self.env = env
        self.rng = np.random.default_rng(seed)

    @abstractmethod
    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The next action."""


def _phrase(label: str) -> re.Pattern[str]:
    return re.compile(r"\b" + r"\s+".join(re.escape(w) for w in label.split()) + r"(es|s)?\b")


class InstructionParser:
    """Finds the labels an instruction mentions: the target (the last object named) and rooms.

    REVERIE and house instructions name the target object last ("... and bring me the white pillow"),
    so the last-mentioned non-room label is taken as the target; longer labels win over their parts.

    Args:
        labels: The environment's label vocabulary.
        rooms: Room types (mentions of these are room cues, not targets).
    """

    def __init__(self, labels: Sequence[str], rooms: Sequence[str] = ()) -> None:
        self.labels = list(labels)
        self.rooms = set(rooms)
        self._patterns = [(k, lab, _phrase(lab)) for k, lab in enumerate(self.labels)]
        self._rooms = [(r, _phrase(r)) for r in rooms]
        self._cache: dict[str, tuple[list[int], list[str]]] = {}

    def parse(self, text: str) -> tuple[list[int], list[str]]:
        """Label ids of target candidates (best first) and the rooms mentioned."""
        hit = self._cache.get(text)
        if hit is None:
            lower = text.lower()
            found: list[tuple[int, int, int]] = []  # (end, length, label id)
            for k, lab, pat in self._patterns:
                if lab in self.rooms:
                    continue
                for m in pat.finditer(lower):
                    found.append((m.end(), len(lab), k))
            found.sort(key=lambda t: (-t[0], -t[1]))
            order = list(dict.fromkeys(k for _, _, k in found))
            rooms = [r for r, pat in self._rooms if pat.search(lower)]
            hit = self._cache[text] = (order, rooms)
        return hit


class ExploredMap:
    """What a planner remembers of the explored map: positions of seen nodes (dead-reckoned from the
    neighbour geometry) and the labels seen at each node (its own and from neighbouring viewpoints)."""

    def __init__(self, max_nodes: int, max_objects: int) -> None:
        self.pos = np.zeros((max_nodes, 3))
        self.seen_labels: dict[int, set[int]] = {}

    def update(self, obs: Obs) -> None:
        node = int(obs["node"])
        here = np.asarray(obs["position"], dtype=np.float64)
        self.pos[node] = here
        nbrs = obs["neighbours"]
        geo = obs["neighbour_geometry"]
        heading = float(obs["heading"][0])
        valid = nbrs >= 0
        ang = geo[valid, 0] + heading
        flat = geo[valid, 2] * np.cos(geo[valid, 1])
        self.pos[nbrs[valid]] = here + np.column_stack([flat * np.sin(ang), flat * np.cos(ang), geo[valid, 2] * np.sin(geo[valid, 1])])
        labels = obs["labels"]
        self.seen_labels.setdefault(node, set()).update(labels[labels >= 0].tolist())
        for j, row in zip(nbrs[valid].tolist(), obs["neighbour_labels"][valid], strict=True):
            self.seen_labels.setdefault(j, set()).update(row[row >= 0].tolist())

    def nearest(self, node: int, candidates: NDArray[np.int64]) -> int:
        """The candidate closest (straight line) to ``node``."""
        d = np.linalg.norm(self.pos[candidates] - self.pos[node], axis=1)
        return int(candidates[int(np.argmin(d))])


def stop_with(env: GraphNavEnv, obs: Obs, target_ids: Sequence[int]) -> int | None:
    """Stop naming the first label slot that shows a target, or None when no target is visible here."""
    labels = obs["labels"]
    for t in target_ids:
        slots = np.flatnonzero(labels == t)
        if slots.size:
            return env.stop_action + 1 + int(slots[0])
    return None
