"""The planner protocol and what planners share: a memory of the explored map and instruction parsing.

A planner is anything with ``reset(env, observation, info, seed)`` and ``act(observation, info) -> int``;
learned policies follow the same protocol. Planners read observations only — the positions of seen
nodes are those of the navigable locations the observations list — except the oracle, which asks the
environment's teacher.
"""

from __future__ import annotations

import math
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
    """What a planner remembers of the explored map.

    Positions of seen nodes (the observed navigable locations), the labels seen at each node
    (its own and from neighbouring viewpoints) and room ids where viewpoints carry them.
    """

    def __init__(self, max_nodes: int, num_labels: int, labels: bool = True, rooms: bool = True) -> None:
        self.labels, self.rooms = labels, rooms  # remember the labels seen, the rooms seen
        self.pos = np.zeros((max_nodes, 3))
        self.xyz: dict[int, list[float]] = {}  # the same positions as Python floats (for few candidates)
        self.seen = np.zeros((max_nodes, max(1, num_labels) if labels else 1), dtype=bool)  # (node, label) seen
        self.read: set[int] = set()  # nodes whose observation was read (it never changes)
        self.room = np.full(max_nodes, -1, dtype=np.int64)  # room id of seen nodes (-1 unknown)

    def update(self, obs: Obs) -> bool:
        """Read an observation (once per node: a viewpoint's observation does not change); True if new."""
        node = int(obs["node"])
        if node in self.read:
            return False
        self.read.add(node)
        nbrs = obs["neighbours"]
        listed = nbrs.tolist()
        k = listed.index(-1) if listed[-1] < 0 else len(listed)  # neighbours first, pads (-1) last
        js = nbrs[:k]
        here, there = obs["position"], obs["neighbour_positions"][:k]
        self.pos[node] = here
        self.pos[js] = there
        self.xyz[node] = here.tolist()
        self.xyz.update(zip(listed[:k], there.tolist(), strict=True))
        if self.labels:
            labels = obs["labels"]
            self.seen[node, labels[labels >= 0]] = True
            rows = obs["neighbour_labels"][:k]
            r, c = np.nonzero(rows >= 0)
            self.seen[js[r], rows[r, c]] = True
        if self.rooms:
            self.room[node] = obs["room"][0]
            self.room[js] = obs["neighbour_rooms"][:k]
        return True

    def nearest(self, node: int, candidates: Sequence[int] | NDArray[np.int64]) -> int:
        """The candidate closest (straight line) to ``node``; the first listed of equally close ones.

        Squared distances are summed as (dx² + dy²) + dz² on both paths, so they agree exactly.
        """
        if len(candidates) <= 12:  # a few: plain Python is faster than numpy's call overhead
            xyz = self.xyz
            try:
                hx, hy, hz = xyz[node]
                best, best_d2 = -1, math.inf
                for v in candidates.tolist() if isinstance(candidates, np.ndarray) else candidates:
                    x, y, z = xyz[v]
                    d2 = (x - hx) * (x - hx) + (y - hy) * (y - hy) + (z - hz) * (z - hz)
                    if d2 < best_d2:
                        best, best_d2 = v, d2
                return int(best)
            except KeyError:  # a node no observation listed: its position is the array's default, 0
                pass
        delta = self.pos[candidates] - self.pos[node]
        delta *= delta
        d2 = delta[:, 0] + delta[:, 1]
        d2 += delta[:, 2]
        return int(np.asarray(candidates)[int(np.argmin(d2))])


def neighbour_count(neighbours: NDArray[np.int64]) -> int:
    """How many entries of an observation's padded ``neighbours`` are real (they come first, pads -1 last)."""
    return int(np.count_nonzero(neighbours >= 0))


def stop_with(env: GraphNavEnv, obs: Obs, target_ids: Sequence[int]) -> int | None:
    """Stop naming the first label slot that shows a target, or None when no target is visible here."""
    if not target_ids:
        return None
    labels = obs["labels"].tolist()
    for t in target_ids:
        if t in labels:
            return int(env.stop_action + 1 + labels.index(t))
    return None
