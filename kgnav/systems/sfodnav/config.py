"""``kgnav train sfodnav``'s typed configuration (the command line is generated from it)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from kgnav.errors import ConfigError
from kgnav.systems.common import Common, check_count
from kgnav.systems.sfodnav.model import SFODNavConfig

__all__ = ["Config"]


@dataclass(frozen=True, kw_only=True)
class Config(SFODNavConfig, Common):
    """Train SF-ODNav's encoder (reconstruction, siamese, contrastive losses), then its successor features.

    --iterations is the successor-feature stage's budget, --encoder-iterations the encoder's; each stage
    resumes from OUT/encoder and OUT/sf. --variant is a row of Table I (sfodnav, no-recon, no-siamese,
    no-contrastive, no-multistep, no-perturbation, dsfn, dsfn-siamese); then the renders' fields
    (--variants, ...) and the successor features' (--gamma, --sigma, ...).
    """

    iterations: int = 1500
    """Successor-feature updates (the protocol of Table I in experiments/sfodnav)."""
    encoder_iterations: int = 500
    """Encoder updates (none with --encoder-from)."""
    encoder_from: str | None = None
    """Reuse the encoder of this run (no encoder training; Fig. 4 / 5)."""
    sf_from: str | None = None
    """Start the SF layers from this run's (pre-trained SF layers, Fig. 4)."""
    eval: tuple[Literal["train", "held-out"], ...] = ()
    """Splits to score every (start, goal) pair on, each into OUT/eval_<split>.json: train (the training
    renders' appearance seed) and held-out (--eval-appearance's renders, the tables' split)."""
    eval_appearance: int = 1000
    """Appearance seed of the held-out renders."""

    def __post_init__(self) -> None:
        Common.__post_init__(self)
        SFODNavConfig.__post_init__(self)
        check_count("encoder_iterations", self.encoder_iterations)
        if self.eval_appearance == self.appearance_seed and "held-out" in self.eval:
            raise ConfigError(
                "eval_appearance",
                self.eval_appearance,
                fix=f"an appearance seed other than the training renders' ({self.appearance_seed})",
            )
