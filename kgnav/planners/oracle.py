"""The oracle: the shortest path to the nearest goal viewpoint, then stop (naming the target on REVERIE)."""

from __future__ import annotations

from typing import Any

from kgnav.envs.teacher import shortest_path_action

from .base import Obs, Planner


class OraclePlanner(Planner):
    """Follows the environment's teacher (privileged: it knows the goal)."""

    name = "oracle"

    def act(self, observation: Obs, info: dict[str, Any]) -> int:
        """The teacher's next hop, or stop."""
        return shortest_path_action(self.env)
