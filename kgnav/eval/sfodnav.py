"""SF-ODNav's all-pairs evaluation of a trained model (SF-ODNav Sec. V-A / V-B) on held-out renders."""

from __future__ import annotations

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from kgnav.envs.grid_env import layout
from kgnav.errors import ConfigError
from kgnav.nn.sf_encoder import StateEncoder
from kgnav.nn.successor import SuccessorFeatures
from kgnav.planners.sfodnav_model import SFODNavConfig, SFODNavModel, embed, world_images

from .grid_pairs import greedy_actions, roll_all

__all__ = ["evaluate_sfodnav", "state_features"]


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
    """All-pairs OSR / PR / timeout / invalid of a model on ``world`` rendered with ``appearance_seed``.

    Every state is shown in one appearance variant drawn by ``view_seed`` (a state looks the same
    whenever it is visited in a run); ψ of every state and ψ(g, stay) are computed once and every start
    rolls towards every goal (or those of ``goals``) at once (:func:`kgnav.eval.grid_pairs.roll_all`). The
    learned policy acts as it is: an invalid move is a failure (SF-ODNav Sec. V-A).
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
    return roll_all(grid, greedy_actions(psi, goals), goals, max_steps=max_steps).summary(grid)


def state_features(
    encoder: StateEncoder, world: str, cfg: SFODNavConfig, appearance_seed: int, view_seed: int = 0
) -> Tensor:
    """φ of every state of ``world``, each in one appearance variant drawn by ``view_seed``."""
    grid = layout(world)
    images = world_images(world, cfg, appearance_seed)
    pick = np.random.default_rng(view_seed).integers(images.shape[0], size=grid.num_states)
    return embed(encoder, images[pick, np.arange(grid.num_states)])
