"""AZHP (adaptive zone-aware hierarchical planner) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from kgnav.systems import System

from .probe import probe

__all__ = ["SYSTEM"]

SYSTEM = System(
    name="azhp",
    paper="Adaptive Zone-aware Hierarchical Planner for Vision-Language Navigation (CVPR 2023)",
    planner="azhp",
    probe=probe,
    package="kgnav.systems.azhp",
)
