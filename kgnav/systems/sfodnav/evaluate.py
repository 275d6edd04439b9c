"""SF-ODNav's all-pairs evaluation of a trained model (SF-ODNav Sec. V-A / V-B) on held-out renders."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from kgnav.envs.grid_env import layout
from kgnav.errors import ConfigError
from kgnav.systems.sfodnav.encoder import StateEncoder
from kgnav.systems.sfodnav.learner import CurveEvaluation
from kgnav.systems.sfodnav.model import SFODNavConfig, SFODNavModel, embed, world_images
from kgnav.systems.sfodnav.pairs import exact_row, far_osr, greedy_actions, roll_all
from kgnav.systems.sfodnav.successor import SuccessorFeatures

__all__ = ["curve_evaluation", "evaluate_sfodnav", "feature_ceiling", "state_features"]


def evaluate_sfodnav(
    model: SFODNavModel | SuccessorFeatures,
    world: str,
    cfg: SFODNavConfig,
    *,
    appearance_seed: int = 1000,
    view_seed: int = 0,
    max_steps: int = 100,
    encoder: StateEncoder | None = None,
    goals: NDArray[np.int64] | None = None,
) -> dict[str, float]:
    """All-pairs OSR / PR / timeout / invalid / ``osr_far`` of a model on ``world`` in ``appearance_seed``'s renders.

    ``osr_far`` is OSR over the pairs whose start is more than 3 cells from the goal. Every state is shown
    in one appearance variant drawn by ``view_seed`` (a state looks the same whenever it is visited in a
    run); ψ of every state and ψ(g, stay) are computed once and every start rolls towards every goal (or
    those of ``goals``) at once (:func:`kgnav.systems.sfodnav.pairs.roll_all`). Invalid actions are masked,
    as the planner masks them with the env's ``info["valid_actions"]`` and as every row of a table does.
    """
    if isinstance(model, SFODNavModel):
        encoder, sf = model.encoder, model.sf
    else:
        sf = model
    if encoder is None:
        raise ConfigError("encoder", None, fix="give the encoder with bare successor features")
    grid = layout(world)
    phi = state_features(encoder, world, cfg, appearance_seed, view_seed)
    was = sf.training
    sf.eval()
    dev = next(sf.parameters()).device
    with torch.no_grad():
        psi = sf(phi.to(dev)).float()
    sf.train(was)
    valid = torch.from_numpy(grid.valid).to(psi.device)  # masked as the planner masks them
    result = roll_all(grid, greedy_actions(psi, goals, valid=valid), goals, max_steps=max_steps)
    return result.summary(grid) | {"osr_far": far_osr(grid, result)}


def feature_ceiling(
    model: SFODNavModel, world: str, *, appearance_seed: int = 1000, view_seed: int = 0, max_steps: int = 100
) -> dict[str, float]:
    """What the run's encoder allows: exact successor features on its φ, and how place-discriminative φ is.

    ``exact_osr`` / ``exact_osr_far``: the greedy policy of eq. 10 on ψ solved in closed form under π̄ with
    the run's γ (:func:`kgnav.systems.sfodnav.successor.closed_form`) from the same φ the network sees,
    invalid moves masked; the network's OSR is read against it. ``locality``: the share of each state's 10
    nearest φ within 3 cells (:func:`kgnav.systems.sfodnav.pairs.locality`).
    """
    cfg, grid = model.config, layout(world)
    phi = state_features(model.encoder, world, cfg, appearance_seed, view_seed).double().cpu().numpy()
    row = exact_row(grid, phi, cfg.sf_config.gamma, max_steps)
    return {"exact_osr": row["osr"], "exact_osr_far": row["osr_far"], "locality": row["locality"]}


def state_features(
    encoder: StateEncoder, world: str, cfg: SFODNavConfig, appearance_seed: int, view_seed: int = 0
) -> Tensor:
    """φ of every state of ``world``, each in one appearance variant drawn by ``view_seed``."""
    grid = layout(world)
    images = world_images(world, cfg, appearance_seed)
    pick = np.random.default_rng(view_seed).integers(images.shape[0], size=grid.num_states)
    return embed(encoder, images[pick, np.arange(grid.num_states)])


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
