"""The oracle: the shortest path to the nearest goal, then stop (naming the target on REVERIE).

It reads the teacher's signals (``info["teacher"]``); the runner adds the ``teacher`` wrapper it needs.
"""

from __future__ import annotations

from typing import Any

from kgnav.contract import Requirements

from .base import Obs, Planner


class OraclePlanner(Planner):
    """Follows the teacher's shortest path (privileged: it knows the goal)."""

    name = "oracle"
    needs = Requirements(teacher=True)

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The teacher's next hop, or stop."""
        return int(info["teacher"].shortest)
