"""Learned graph operators (torch): AZHP's zone partition, zone selection, state switcher, navigator.

Lower layers never import this package; it converts graphs to padded dense tensors at its boundary.
"""

from __future__ import annotations

from .azhp import VARIANTS, AZHPConfig, AZHPModel
from .gzs import GoalZoneSelection
from .navigator import ZoneNavigator
from .ssm import StateSwitcher
from .szp import Partition, SceneZonePartition, centre_probs
from .zones import heuristic_centres, heuristic_partition, heuristic_partitions, zone_number

__all__ = [
    "VARIANTS",
    "AZHPConfig",
    "AZHPModel",
    "GoalZoneSelection",
    "Partition",
    "SceneZonePartition",
    "StateSwitcher",
    "ZoneNavigator",
    "centre_probs",
    "heuristic_centres",
    "heuristic_partition",
    "heuristic_partitions",
    "zone_number",
]
