"""HSPNav (object navigation with hierarchical scene priors) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from kgnav.systems import System

from .probe import probe

__all__ = ["SYSTEM"]

SYSTEM = System(
    name="hspnav",
    paper="HSPNav: Hierarchical Scene Prior Learning for Visual Semantic Navigation Towards Real Settings",
    planner="hspnav",
    probe=probe,
    package="kgnav.systems.hspnav",
)
