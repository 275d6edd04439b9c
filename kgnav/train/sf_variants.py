"""SF-ODNav's Table I rows as training recipes (no heavy imports: the CLI lists them)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["VARIANTS", "Recipe"]


@dataclass(frozen=True)
class Recipe:
    """What a variant trains: loss weights of the encoder, the n of eq. 7, and eq. 8's perturbation."""

    recon: float
    siamese: float
    contrastive: float
    n_step: int
    perturb: bool


VARIANTS = {
    "sfodnav": Recipe(1.0, 1.0, 1.0, 3, True),
    "no-recon": Recipe(0.0, 1.0, 1.0, 3, True),
    "no-siamese": Recipe(1.0, 0.0, 1.0, 3, True),
    "no-contrastive": Recipe(1.0, 1.0, 0.0, 3, True),
    "no-multistep": Recipe(1.0, 1.0, 1.0, 1, True),
    "no-perturbation": Recipe(1.0, 1.0, 1.0, 3, False),
    "dsfn": Recipe(1.0, 0.0, 0.0, 1, False),
    "dsfn-siamese": Recipe(0.0, 1.0, 0.0, 1, False),
}
"""SF-ODNav Table I's rows: the method, its ablations and the two successor-feature baselines."""
