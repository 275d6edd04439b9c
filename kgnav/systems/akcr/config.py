"""``kgnav train akcr``'s typed configuration (the command line is generated from it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from kgnav.envs.tasks import ASKNAV_SPLITS
from kgnav.errors import ConfigError
from kgnav.systems.akcr.model import AKCRConfig
from kgnav.systems.common import Common, check_count

__all__ = ["Config"]


@dataclass(frozen=True, kw_only=True)
class Config(Common):
    """Train AKCR-AH (or an ablation, or VNLA-Direct) on ASKNAV's training houses with student forcing.

    --variant picks the row: AK (full), NQ (never asks), NK (no knowledge), NQK (neither),
    vnla-direct. Then `kgnav run --env asknav --checkpoint OUT`.
    """

    iterations: int = 200
    """Update budget (experiments/akcr's protocol)."""
    model: AKCRConfig = field(default_factory=lambda: AKCRConfig(batch=32, lr=5e-4))
    """The network (its variant picks AK, NQ, NK, NQK or VNLA-Direct), its batch and learning rate (the paper's
    100 and 1e-4; 32 and 5e-4 here, experiments/akcr's protocol: fewer, smaller updates on CPU)."""
    episodes: int | None = None
    """Training episodes (None: the split's 12,000)."""
    house_seed: int = 0
    """Seed of the houses (the env's)."""
    knowledge: str = ""
    """Shared knowledge folder (default: $KGNAV_DATA/knowledge)."""
    room_houses: int = 100
    """Training houses whose doors initialise A_R."""
    assisted: float = 1.0
    """Share of training episodes the assistant may help in (1: all, the paper's); the rest run unhelped."""
    rollout: Literal["sample", "greedy"] = "greedy"
    """The training episodes' own action where the assistant does not step in: greedy (argmax p_t, the action
    evaluation takes; experiments/akcr's protocol) or sample (a_t ~ p_t, the paper's student forcing, Sec.
    5.5.1). Sampled episodes return by chance where the teacher then says "the same way again", and the
    policy learns to walk back to a visited neighbour (experiments/akcr/README.md)."""
    eval: tuple[str, ...] = ()
    """Then score these splits (val_seen val_unseen)."""
    eval_episodes: int | None = None
    """At most this many episodes per split."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_count("room_houses", self.room_houses)
        if not 0.0 <= self.assisted <= 1.0:
            raise ConfigError("assisted", self.assisted, fix="a share in [0, 1] (1: the assistant in every episode)")
        for name in ("episodes", "eval_episodes"):
            if getattr(self, name) is not None:
                check_count(name, getattr(self, name))
        for split in self.eval:  # before training, not after it
            if split not in ASKNAV_SPLITS:
                raise ConfigError("eval", split, fix=f"one of ASKNAV's splits: {', '.join(ASKNAV_SPLITS)}")
