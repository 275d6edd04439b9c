"""The random planner: a uniformly random navigable neighbour, or stop (naming a random visible object).

On tasks without node actions (grid worlds) it picks uniformly among all actions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from kgnav.contract import Requirements

from .base import Obs, Planner


class RandomPlanner(Planner):
    """Uniform over the navigable neighbours and stop (over every action where actions are motions).

    Args:
        min_steps: Steps before stopping is allowed (0: stop is one choice among the neighbours).
    """

    name = "random"
    needs = Requirements()

    def __init__(self, min_steps: int = 0) -> None:
        self.min_steps = min_steps

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """A uniformly random neighbour or stop."""
        if not self.task.graph:
            return int(self.rng.integers(self.task.num_actions))
        nbrs = observation["neighbours"]
        nbrs = nbrs[nbrs >= 0]
        can_stop = int(observation["step"]) >= self.min_steps
        k = int(self.rng.integers(nbrs.size + int(can_stop)))
        if k < nbrs.size:
            return int(nbrs[k])
        slots = np.flatnonzero(observation["labels"] >= 0)
        return self.task.stop_naming(int(self.rng.choice(slots))) if slots.size else self.task.stop_action
