"""SF-ODNav's tiny task: every start-goal pair of the small world X2, in the appearance it trained on."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kgnav.systems import Probe, Verdict

__all__ = ["probe", "tiny_run"]


def _config() -> Any:
    from kgnav.envs.grid_images import ImageConfig
    from kgnav.systems.sfodnav.encoder import SFConfig
    from kgnav.systems.sfodnav.model import SFODNavConfig

    return SFODNavConfig(
        world="X2",
        image=ImageConfig(variants=1),
        sf=SFConfig(dim=16, sigma=0.02),
        channels=8,
        hidden=32,
        pair_batch=16,
        sf_batch=64,
        target_every=10,
        augment_copies=1,
    )


def _solve(folder: Path) -> Verdict:
    from kgnav.systems.sfodnav.evaluate import evaluate_sfodnav
    from kgnav.systems.sfodnav.learner import train_sfodnav
    from kgnav.systems.sfodnav.model import load_sfodnav

    cfg = _config()
    train_sfodnav(cfg, folder, encoder_iterations=150, sf_iterations=400, seed=0, threads=1, quiet=True)
    result = evaluate_sfodnav(load_sfodnav(folder), "X2", cfg, appearance_seed=cfg.appearance_seed, max_steps=40)
    return Verdict("OSR over every pair of X2, in its training render", float(result["osr"]), 0.9)


def _learners() -> list[tuple[str, Any, int]]:
    import copy

    from kgnav.systems.sfodnav.learner import EncoderLearner, SuccessorLearner

    cfg = _config()
    encoder = EncoderLearner(cfg, 0)
    frozen = copy.deepcopy(encoder._model.encoder).requires_grad_(False)  # the encoder's own stay trainable
    return [("encoder", encoder, 2), ("sf", SuccessorLearner(cfg, frozen, 0), 2)]


def probe() -> Probe:
    """See the module docstring."""
    return Probe("X2, one render, 150 encoder and 400 successor-feature updates", _solve, _learners)


def tiny_run(folder: Path) -> str:
    """An untrained tiny SF-ODNav model's run on env 1 (the contract meta test's checkpoint)."""
    import torch

    from kgnav.systems.sfodnav.encoder import SFConfig, StateEncoder
    from kgnav.systems.sfodnav.model import SFODNavConfig, SFODNavModel
    from kgnav.systems.sfodnav.successor import SuccessorFeatures

    torch.manual_seed(0)
    cfg = SFODNavConfig(world="env1", sf=SFConfig(dim=16), channels=8, hidden=16)
    SFODNavModel(cfg, StateEncoder(32, 96, 16, 8), SuccessorFeatures(16, 4, 16)).save(folder)
    return str(folder)
