"""Planners: decision makers behind one protocol (``reset`` then ``act(observation, info) -> action``).

Non-learned planners ship here — ``random``, ``oracle``, ``frontier`` and ``knowledge`` — each named in
kgnav's registry (``kgnav run --planner NAME``).
"""

from __future__ import annotations

from typing import Any

from kgnav.registry import get, register

from .base import ExploredMap, InstructionParser, Planner

__all__ = ["ExploredMap", "InstructionParser", "Planner", "make_planner"]

for _name, _path in {
    "random": "kgnav.planners.random:RandomPlanner",
    "oracle": "kgnav.planners.oracle:OraclePlanner",
    "frontier": "kgnav.planners.frontier:FrontierPlanner",
    "knowledge": "kgnav.planners.knowledge:KnowledgePlanner",
    "azhp": "kgnav.planners.azhp:AZHPPlanner",
}.items():
    register("planner", _name, _path)


def make_planner(name: str, **kwargs: Any) -> Planner:
    """Build a registered planner by name."""
    planner: Planner = get("planner", name)(**kwargs)
    return planner
