"""``kgnav train smcn``'s typed configuration (the command line is generated from it)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from kgnav.systems.common import Common, check_count
from kgnav.systems.smcn.learner import SMCNRun

__all__ = ["Config"]


@dataclass(frozen=True, kw_only=True)
class Config(SMCNRun, Common):
    """Train HSPNav's semantic map completion network on objectnav houses, then score it on held-out ones.

    Completion samples are random walks in the training houses (the last 5 frames observed); the table
    (OUT/table.json) sets the network against the floor and nearest-label fills.
    """

    iterations: int = 1100
    """Update budget."""
    test_houses: int = 40
    """Held-out houses the table is scored on."""
    eval: tuple[Literal["test"], ...] = ("test",)
    """Splits to score the trained network on: test, the held-out houses (--eval with no split skips it)."""

    def __post_init__(self) -> None:
        Common.__post_init__(self)
        SMCNRun.__post_init__(self)
        check_count("test_houses", self.test_houses)
