"""SF-ODNav (successor features in image grid worlds) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from kgnav.systems import System

from .probe import probe, tiny_run

__all__ = ["SYSTEM"]

SYSTEM = System(
    name="sfodnav",
    paper="SF-ODNav: Successor Feature Framework for Map-less Target-Driven Outdoor Visual Navigation",
    planner="sfodnav",
    probe=probe,
    tiny_run=tiny_run,
    runs_on={"grid": {}},
    package="kgnav.systems.sfodnav",
)
