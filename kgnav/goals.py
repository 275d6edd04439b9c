"""HSPNav's object-goal task constants, below the environments so that planners and services read them too.

The objectnav environment (:mod:`kgnav.envs.objectnav`) draws its episodes over these goals; planners
(the frontier and knowledge planners, HSPNav's perception) and the sub-goal service name them without
importing an environment.
"""

from __future__ import annotations

__all__ = ["GOALS", "GOAL_CLASSES", "PAPER_GOAL_COUNTS"]

GOALS = ("bed", "counter", "shower", "sink", "sofa", "table", "toilet")
"""HSPNav Sec. IV-A: the 7 goal categories."""
GOAL_CLASSES = {
    "bed": ("bed",),
    "counter": ("kitchen counter",),
    "shower": ("shower",),
    "sink": ("sink",),
    "sofa": ("sofa",),
    "table": ("dining table", "coffee table", "side table", "patio table", "console table"),
    "toilet": ("toilet",),
}
"""Which house classes count as each goal category."""
PAPER_GOAL_COUNTS = {"bed": 48, "counter": 66, "shower": 70, "sink": 82, "sofa": 53, "table": 340, "toilet": 28}
"""HSPNav Sec. IV-A's 687 test episodes by goal category, counted in the authors' ``data/val.json`` (shared as
``hspnav_vg_relations/objectnav_val_episodes.json``; a test recounts it there)."""
