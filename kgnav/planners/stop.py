"""The trivial row: stop at once (``always stop`` on graph and object navigation, ``always stay`` in grid worlds).

A learned policy that does no better than stopping where it starts has learned nothing about the task;
every results table carries this row on the same episodes (its success is the share of episodes that
start within the goal's radius).
"""

from __future__ import annotations

from typing import Any

from kgnav.contract import Requirements

from .base import Obs, Planner


class StopPlanner(Planner):
    """Chooses the task's stop action (SF-ODNav's "stay") on the first step."""

    name = "stop"
    needs = Requirements()

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The task's stop action."""
        return int(self.task.stop_action)
