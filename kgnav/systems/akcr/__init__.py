"""AKCR-AH (external knowledge reasoning with an assistant's help) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from kgnav.systems import System

from .probe import probe, tiny_run

__all__ = ["SYSTEM"]

SYSTEM = System(
    name="akcr",
    paper="Incorporating External Knowledge Reasoning for Vision-and-Language Navigation with Assistant's Help "
    "(Appl. Sci. 2022)",
    planner="akcr",
    probe=probe,
    tiny_run=tiny_run,
    runs_on={"asknav": {}},
    package="kgnav.systems.akcr",
    needs_data="knowledge",
)
