"""``kgnav train hspnav``'s typed configuration (the command line is generated from it)."""

from __future__ import annotations

from dataclasses import dataclass

from kgnav.systems.common import Common
from kgnav.systems.hspnav.learner import HSPNavRun

__all__ = ["Config"]


@dataclass(frozen=True, kw_only=True)
class Config(HSPNavRun, Common):
    """Train HSPNav's sub-goal Q-network (eq. 1, Double DQN) on objectnav's training houses.

    The run's fields (episodes, replay, ε schedule, the teacher phase) are
    :class:`~kgnav.systems.hspnav.learner.HSPNavRun`'s;
    then the network's (--no-gsp: the −GSP row).
    """

    iterations: int = 3000
    """Update budget (the protocol of HSPNav's tables, experiments/hspnav/tables.py)."""

    def __post_init__(self) -> None:
        Common.__post_init__(self)
        HSPNavRun.__post_init__(self)
