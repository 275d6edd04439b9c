"""SF-ODNav's tiny task: every start-goal pair of the ``tiny`` world (192 states), in the render it trained on.

The system's two learners are read against what each can reach. The greedy policy of eq. 10 is as good
as the features φ let it be even with exact successor features: on ``tiny``, exact ψ on centred pixels
reach 78 % OSR and on the φ the probe's encoder learns about 80 % (not 100 %: a linear reward on 16
features does not rank every state by its distance to every goal). So the verdict is the trained
network's OSR over the OSR that exact successor features on its own φ reach (``exact_row``): the
successor-feature stage must bring eq. 10 within 10 % of its features' ceiling, and the encoder must
learn a φ on which that ceiling is worth reaching (``CEILING_FLOOR``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kgnav.systems import Probe, Verdict

__all__ = ["probe", "tiny_run"]

ENCODER_ITERATIONS, SF_ITERATIONS = 150, 3000
"""Measured: the verdict is 0.94 at 3,000 and 4,000 successor-feature updates, 0.87 at 2,000 (28 s in all)."""
CEILING_FLOOR = 0.7
"""The exact ceiling on the learned φ must reach this OSR. Measured: an untrained encoder's φ allow 0.60 (and
the network on it reaches 0.15), one encoder update's 0.65 (0.36), the probe's 150 updates' 0.80 (0.75);
centred pixels allow 0.78."""


def _config() -> Any:
    from kgnav.envs.grid_images import ImageConfig
    from kgnav.systems.sfodnav.encoder import SFConfig
    from kgnav.systems.sfodnav.model import SFODNavConfig

    return SFODNavConfig(
        world="tiny",
        image=ImageConfig(variants=1),
        sf=SFConfig(dim=16, sigma=0.02),
        channels=8,
        hidden=128,
        pair_batch=16,
        sf_batch=256,
        target_every=10,
        augment_copies=1,
        sf_lr=1e-3,
        sf_lr_end=0.02,
    )


def _solve(folder: Path) -> Verdict:
    from kgnav.systems.sfodnav.evaluate import evaluate_sfodnav, feature_ceiling
    from kgnav.systems.sfodnav.learner import train_sfodnav
    from kgnav.systems.sfodnav.model import load_sfodnav

    cfg = _config()
    train_sfodnav(
        cfg, folder, encoder_iterations=ENCODER_ITERATIONS, sf_iterations=SF_ITERATIONS, seed=0, threads=1, quiet=True
    )
    model = load_sfodnav(folder)
    seen = {"appearance_seed": cfg.appearance_seed, "max_steps": 40}
    osr = float(evaluate_sfodnav(model, cfg.world, cfg, **seen)["osr"])
    ceiling = float(feature_ceiling(model, cfg.world, **seen)["exact_osr"])
    what = f"OSR {osr:.3f} over every pair of {cfg.world}, over the {ceiling:.3f} exact ψ on its φ reach"
    if ceiling < CEILING_FLOOR:
        return Verdict(f"{what} (a ceiling under {CEILING_FLOOR}: the encoder did not learn)", 0.0, 0.9)
    return Verdict(what, osr / ceiling, 0.9)


def _learners() -> list[tuple[str, Any, int]]:
    import copy

    from kgnav.systems.sfodnav.learner import EncoderLearner, SuccessorLearner

    cfg = _config()
    encoder = EncoderLearner(cfg, 0)
    frozen = copy.deepcopy(encoder._model.encoder).requires_grad_(False)  # the encoder's own stay trainable
    return [("encoder", encoder, 2), ("sf", SuccessorLearner(cfg, frozen, 0), 2)]


def probe() -> Probe:
    """See the module docstring."""
    return Probe(
        f"tiny (192 states), one render, {ENCODER_ITERATIONS} encoder and {SF_ITERATIONS} successor-feature updates",
        _solve,
        _learners,
    )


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
