"""Navigation graphs: ``NavGraph``, sub-graph views, loaders and conversions (no torch here).

The names below load on first use, so a submodule that needs no numpy (``kgnav.graph.grid_layouts``, whose
world names the CLI's parser lists) imports without numpy and scipy: ``kgnav eval`` starts reading its
predictions file in a second process before this process pays for them.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from kgnav.graph.explored import ExploredMap
    from kgnav.graph.mp3d import MatterportScans, load_connectivity
    from kgnav.graph.navgraph import NavGraph, NavGraphView

__all__ = ["ExploredMap", "MatterportScans", "NavGraph", "NavGraphView", "load_connectivity"]

_HOME = {
    "ExploredMap": "explored",
    "MatterportScans": "mp3d",
    "load_connectivity": "mp3d",
    "NavGraph": "navgraph",
    "NavGraphView": "navgraph",
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'kgnav.graph' has no attribute {name!r}")
    value = getattr(import_module(f"kgnav.graph.{_HOME[name]}"), name)
    globals()[name] = value
    return value
