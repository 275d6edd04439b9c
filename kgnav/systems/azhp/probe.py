"""AZHP's tiny task: eight episodes of one procedural house, imitation with the zone losses."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kgnav.systems import Probe, Verdict

__all__ = ["probe", "tiny_run"]

SMALL: dict[str, Any] = {"dim": 32, "width": 16, "heads": 4, "layers": 1, "batch": 8}
HOUSE = {"seed": 0, "episodes": 8, "per_house": 8}
MAX_STEPS = 15


def _spec(**kw: Any) -> Any:
    from kgnav.systems.azhp.learner import TrainSpec

    return TrainSpec(env="house", env_kwargs={**HOUSE, "max_steps": MAX_STEPS}, threads=1, **kw)


def _solve(folder: Path) -> Verdict:
    from kgnav.eval.runner import RunSpec, run
    from kgnav.systems.azhp.learner import train_azhp
    from kgnav.systems.azhp.model import AZHPConfig

    cfg = AZHPConfig(variant="full", aux_fraction=1.0, lr=1e-3, max_steps=MAX_STEPS, **SMALL)
    train_azhp(cfg, _spec(iterations=60), folder, quiet=True)
    spec = RunSpec("house", "azhp", {**HOUSE, "max_steps": MAX_STEPS}, {"checkpoint": str(folder)})
    return Verdict("success on the 8 training episodes", float(run(spec).summary["sr"]), 0.9)


def _learners() -> list[tuple[str, Any, int]]:
    from typing import get_args

    from kgnav.systems.azhp.learner import AZHPLearner
    from kgnav.systems.azhp.model import AZHPConfig, Variant

    out = []
    for variant in get_args(Variant):  # one pre-training update, then imitation + zone losses, then RL
        cfg = AZHPConfig(variant=variant, aux_fraction=0.5, max_steps=MAX_STEPS, **SMALL)
        out.append((variant, AZHPLearner(cfg, _spec(iterations=2, pretrain_iterations=1)), 3))
    return out


INERT = {
    "szp.w_h": "AZHP eq. 6, s_ij = σ([h_i W_H, h_j] W_S), splits into h_i W_H W_S[:D] + h_j W_S[D:]; the first "
    "term is the same along row i, so every row softmax over j (Z = S H, and P over the centres) cancels it "
    "wherever σ is linear. W_H learns only where a row's pre-activations straddle LeakyReLU's kink, which on "
    "these node features (a component shared by every node) they never do; the authors' AdaptiveZonePartition "
    "(chengaopro/AZHP, zonemodel.py: self.lin on the target node, softmax over its sources) has the same form",
}
"""Groups the paper's equations leave without a gradient on this task (see :class:`kgnav.systems.Probe`)."""


def probe() -> Probe:
    """See the module docstring."""
    return Probe("8 episodes of one house, D_h 32, 60 updates of 8 episodes", _solve, _learners, inert=INERT)


def tiny_run(folder: Path) -> str:
    """An untrained tiny AZHP model's run (the contract meta test's checkpoint)."""
    import torch

    from kgnav.systems.azhp.model import AZHPConfig, AZHPModel, save_model

    torch.manual_seed(0)
    return str(save_model(folder, AZHPModel(AZHPConfig(dim=16, width=8, heads=2, layers=1))))
