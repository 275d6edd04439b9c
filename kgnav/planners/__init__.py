"""Planners: decision makers behind one protocol (``reset`` then ``act(observation, info) -> action``).

Non-learned planners ship here — ``random``, ``stop``, ``oracle``, ``frontier`` and ``knowledge`` — each named in
kgnav's registry (``kgnav run --planner NAME``; the names are listed in ``kgnav.registry``). A learned
system's planner is its agent (``kgnav/systems/<name>/agent.py``), registered under the system's name.
"""

from __future__ import annotations

from typing import Any

from kgnav.registry import get

from .base import ExploredMap, InstructionParser, Planner

__all__ = ["ExploredMap", "InstructionParser", "Planner", "make_planner"]


def make_planner(name: str, **kwargs: Any) -> Planner:
    """Build a registered planner by name."""
    planner: Planner = get("planner", name)(**kwargs)
    return planner
