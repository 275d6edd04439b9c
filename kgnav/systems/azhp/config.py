"""``kgnav train azhp``'s typed configuration (the command line is generated from it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from kgnav.errors import ConfigError
from kgnav.systems.azhp.model import AZHPConfig
from kgnav.systems.common import Common, check_count

__all__ = ["Config"]


@dataclass(frozen=True, kw_only=True)
class Config(Common):
    """Train AZHP with imitation, the auxiliary zone losses and hierarchical RL (AZHP, CVPR 2023).

    The defaults are the protocol of AZHP's table (experiments/azhp): REVERIE's training split, the full model
    (Table 4 row #4), 400 updates of single-step pre-training (64 samples each), then 200 of fine-tuning
    on 8 episodes each.
    """

    iterations: int = 200
    """Update budget of fine-tuning (after --pretrain-iterations)."""
    env: Literal["reverie", "r2r", "house"] = "reverie"
    """Training environment: real scans (REVERIE, R2R) or procedural houses."""
    split: str = "train"
    """Annotation split on real scans."""
    episodes: int = 2000
    """House episodes to train on (--env house)."""
    pretrain_iterations: int = 400
    """Updates of single-step pre-training first (batches of 64 samples from teacher trajectories, Sec. 4.2)."""
    processes: int = 1
    """Data-parallel processes, each stepping batch / N episodes of every update (gloo on CPU; one GPU each
    with --device cuda)."""
    ray: str | None = None
    """Place the processes of rank 1 and up on Ray: local (a local cluster) or a cluster's ADDRESS; rank 0,
    the progress and the run folder stay on this machine (None: this machine's processes)."""
    model: AZHPConfig = field(default_factory=AZHPConfig)
    """The model and its losses (variant: a row of Table 4)."""
    eval: tuple[str, ...] = ()
    """After training, score these splits (val_seen val_unseen; on --env house: val)."""
    eval_episodes: int | None = None
    """At most this many episodes per split, evenly spaced over it (houses: default 200)."""
    workers: int = 2
    """Processes for evaluation."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_count("episodes", self.episodes)
        check_count("pretrain_iterations", self.pretrain_iterations, 0)
        check_count("processes", self.processes)
        if self.ray is not None and self.processes == 1:
            raise ConfigError(
                "ray", self.ray, fix="Ray places the processes of rank 1 and up: add --processes 2 or more"
            )
        check_count("workers", self.workers)
        if self.eval_episodes is not None:
            check_count("eval_episodes", self.eval_episodes)
