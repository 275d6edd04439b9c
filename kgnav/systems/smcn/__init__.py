"""SMCN (HSPNav's semantic map completion) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from kgnav.systems import System

from .probe import probe

__all__ = ["SYSTEM"]

SYSTEM = System(
    name="smcn",
    paper="HSPNav: Hierarchical Scene Prior Learning for Visual Semantic Navigation Towards Real Settings "
    "(the local scene prior's completion network)",
    planner=None,
    probe=probe,
    package="kgnav.systems.smcn",
)
