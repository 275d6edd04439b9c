"""SMCN (HSPNav's semantic map completion) as a kgnav system; see :mod:`kgnav.systems`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kgnav.systems import System

from .probe import probe


def _load(run: str | Path, device: str = "cpu") -> Any:
    """The completion network of a run, its categories and its run (:func:`.evaluate.load_smcn`)."""
    from .evaluate import load_smcn

    return load_smcn(run, device)


__all__ = ["SYSTEM"]

SYSTEM = System(
    name="smcn",
    paper="HSPNav: Hierarchical Scene Prior Learning for Visual Semantic Navigation Towards Real Settings "
    "(the local scene prior's completion network)",
    planner=None,
    probe=probe,
    package="kgnav.systems.smcn",
    load=_load,
)
