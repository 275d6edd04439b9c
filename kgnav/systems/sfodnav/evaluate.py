"""SF-ODNav's evaluations: the learning-curve callback the successor-feature stage logs (Fig. 4 / 5)."""

from __future__ import annotations

from typing import Any

from kgnav.eval.sfodnav import evaluate_sfodnav
from kgnav.nn.successor import SuccessorFeatures
from kgnav.planners.sfodnav_model import SFODNavConfig
from kgnav.train.sfodnav import CurveEvaluation

__all__ = ["curve_evaluation"]


def curve_evaluation(
    world: str, other: str | None, encoder: Any, cfg: SFODNavConfig, appearance_seed: int
) -> CurveEvaluation:
    """OSR on every (start, goal) pair of ``world`` (and of ``other``: ``osr_transfer``) in held-out renders.

    The successor-feature stage calls it every ``eval_every`` updates with the features in training.
    """

    def evaluate(sf: SuccessorFeatures) -> dict[str, float]:
        out = {"osr": evaluate_sfodnav(sf, world, cfg, encoder=encoder, appearance_seed=appearance_seed)["osr"]}
        if other is not None:
            result = evaluate_sfodnav(sf, other, cfg, encoder=encoder, appearance_seed=appearance_seed)
            out["osr_transfer"] = result["osr"]
        return {k: float(v) for k, v in out.items()}

    return evaluate
