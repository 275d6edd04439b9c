"""HSPNav (object navigation with hierarchical scene priors) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from kgnav.systems import System

from .probe import probe, tiny_run

__all__ = ["SYSTEM"]

SYSTEM = System(
    name="hspnav",
    paper="HSPNav: Hierarchical Scene Prior Learning for Visual Semantic Navigation Towards Real Settings",
    planner="hspnav",
    probe=probe,
    tiny_run=tiny_run,
    runs_on={"objectnav": {"actions": "subgoal", "local_map": 32}},
    package="kgnav.systems.hspnav",
)
