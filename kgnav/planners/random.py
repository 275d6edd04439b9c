"""The random planner: a uniformly random navigable neighbour, or stop (naming a random visible object).

In the local layout (ASKNAV's) it picks a neighbour slot or stop; on tasks without node actions (grid
worlds) it picks uniformly among all actions. :attr:`RandomPlanner.action_probs` is the distribution it
drew from (what the assistant's "uncertain" rule reads: a random agent is as confused as can be).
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

    action_probs: np.ndarray | None = None

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """A uniformly random neighbour or stop."""
        if not self.task.graph and not self.task.neighbour_actions:
            valid = info.get("valid_actions")  # grid worlds: uniform over the valid actions
            if valid is not None:
                return int(self.rng.choice(np.flatnonzero(valid)))
            return int(self.rng.integers(self.task.num_actions))
        can_stop = int(observation["step"]) >= self.min_steps
        if self.task.neighbour_actions:  # local layout: a neighbour slot, or stop
            choices = np.flatnonzero(observation["neighbours"] >= 0)
            if can_stop or choices.size == 0:
                choices = np.append(choices, self.task.stop_action)
            self.action_probs = np.zeros(self.task.num_actions)
            self.action_probs[choices] = 1.0 / choices.size
            return int(self.rng.choice(choices))
        nbrs = observation["neighbours"]
        nbrs = nbrs[nbrs >= 0]
        k = int(self.rng.integers(nbrs.size + int(can_stop)))
        if k < nbrs.size:
            return int(nbrs[k])
        slots = np.flatnonzero(observation["labels"] >= 0)
        return self.task.stop_naming(int(self.rng.choice(slots))) if slots.size else self.task.stop_action
