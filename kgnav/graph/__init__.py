"""Navigation graphs: ``NavGraph``, sub-graph views, loaders and conversions (no torch here)."""

from kgnav.graph.explored import ExploredMap
from kgnav.graph.mp3d import MatterportScans, load_connectivity
from kgnav.graph.navgraph import NavGraph, NavGraphView

__all__ = ["ExploredMap", "MatterportScans", "NavGraph", "NavGraphView", "load_connectivity"]
