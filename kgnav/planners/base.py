"""The planner protocol and what planners share: instruction parsing and stopping on a visible target.

A planner implements the agent contract of :mod:`kgnav.contract`: ``reset(task, observation, info, *, seed)``
then ``act(observation, info) -> int``; learned policies follow the same protocol. Planners read the task
description and observations only — the positions of seen nodes are those of the navigable locations the
observations list, kept in an :class:`~kgnav.graph.explored.ExploredMap` — and the oracle reads the
teacher's signals that the ``teacher`` wrapper puts in ``info``. No planner holds an environment.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from kgnav.contract import Requirements, TaskSpec, require
from kgnav.graph.explored import ExploredMap, neighbour_count

__all__ = ["ExploredMap", "InstructionParser", "Obs", "Planner", "neighbour_count", "stop_with"]

Obs = dict[str, Any]


class Planner(ABC):
    """Decides actions from observations, behind the agent contract (:class:`kgnav.contract.Agent`).

    Attributes:
        name: The registry name.
        needs: What the planner needs of a task; :meth:`reset` raises
            :class:`~kgnav.errors.IncompatibleAgent` listing what is missing.
    """

    name = "planner"
    needs = Requirements(graph=True)

    def reset(self, task: TaskSpec, observation: Obs, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Start an episode of ``task`` (checked against :attr:`needs`)."""
        require(self.name, self.needs, task, info)
        self.task = task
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


def stop_with(task: TaskSpec, obs: Obs, target_ids: Sequence[int]) -> int | None:
    """Stop naming the first label slot that shows a target, or None when no target is visible here."""
    if not target_ids:
        return None
    labels = obs["labels"].tolist()
    for t in target_ids:
        if t in labels:
            return task.stop_naming(labels.index(t))
    return None
