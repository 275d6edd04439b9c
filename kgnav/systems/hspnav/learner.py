"""``train(config, out)`` for HSPNav: Double DQN over local-map sub-goals on the shared loop."""

from __future__ import annotations

from pathlib import Path

from kgnav.systems.common import Run, project

from .config import Config

__all__ = ["train"]


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) HSPNav's Q-network into ``out``."""
    from kgnav.train.hspnav import HSPNavRun, train_hspnav

    return Run(Path(out), train_hspnav(project(config, HSPNavRun), out, **config.loop_options()))
