"""AZHP (adaptive zone-aware hierarchical planner) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from kgnav.systems import System

from .probe import probe, tiny_run

__all__ = ["SYSTEM"]

SYSTEM = System(
    name="azhp",
    paper="Adaptive Zone-aware Hierarchical Planner for Vision-Language Navigation (CVPR 2023)",
    planner="azhp",
    probe=probe,
    tiny_run=tiny_run,
    runs_on={"house": {}, "asknav": {}, "r2r": {}, "reverie": {}},
    package="kgnav.systems.azhp",
)
