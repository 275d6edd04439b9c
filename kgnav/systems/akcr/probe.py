"""AKCR-AH's tiny task: eight short ASKNAV-style episodes of the training houses, solved without the assistant.

Short: a step limit of 12 keeps episodes of at most 11 hops, so that the task asks the learner to imitate
the teacher on its training episodes, not to be right twenty times in a row; trained with the assistant
(as AK is), it must then reach the goal and stop there alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kgnav.systems import Probe, Verdict

__all__ = ["probe", "tiny_run"]

ENV = {"split": "train", "episodes": 8, "per_house": 8, "max_steps": 12}
ITERATIONS, LR = 140, 4e-3
"""The budget: 140 updates at lr 4e-3 solve 8/8 in 45 s on one core (200 at 2e-3 took 66-69 s in CI, over the
60 s a case may take); 100 updates solve 6/8, and 120 at lr 3e-3 solve 5/8."""


def _solve(folder: Path) -> Verdict:
    from dataclasses import replace

    from kgnav.systems.akcr.evaluate import evaluate_akcr
    from kgnav.systems.akcr.learner import tiny_run, train_akcr

    run = replace(tiny_run("AK", lr=LR), env=ENV)
    train_akcr(run, folder, iterations=ITERATIONS, seed=0, threads=1, quiet=True)
    rows = evaluate_akcr(folder, "train", 8, batch=8, ask=False, env={"per_house": 8, "max_steps": 12})
    success = sum(r["sr"] for r in rows) / len(rows)
    return Verdict("success without help on the 8 training episodes", float(success), 0.9)


def _learners() -> list[tuple[str, Any, int]]:
    from dataclasses import replace
    from typing import get_args

    from kgnav.systems.akcr.learner import AKCRLearner, tiny_run
    from kgnav.systems.akcr.model import AKCRVariant

    return [(v, AKCRLearner(replace(tiny_run(v), env=ENV), 0), 2) for v in get_args(AKCRVariant)]


def probe() -> Probe:
    """See the module docstring."""
    return Probe(
        f"8 episodes of ≤ 11 hops in a training house, width 32, {ITERATIONS} updates of 4 episodes at lr {LR:g}",
        _solve,
        _learners,
    )


def tiny_run(folder: Path) -> str | None:
    """An untrained tiny AKCR-AH model for the contract test's asknav env (``None`` without its knowledge data)."""
    from kgnav.paths import data_root

    if not (data_root() / "knowledge" / "vg1600_bottomup").is_dir():
        return None
    import torch

    from kgnav.envs import make
    from kgnav.systems.akcr.model import AKCRConfig, AKCRModel
    from kgnav.systems.akcr.policy import knowledge_inputs, save_akcr

    torch.manual_seed(0)
    vocabulary = make("asknav", seed=2, episodes=3, per_house=3).vocabulary  # type: ignore[attr-defined]
    inputs, _ = knowledge_inputs(vocabulary.labels, vocabulary.rooms)
    model = AKCRModel(AKCRConfig(width=16, hidden=16, confidence=4, heads=2), inputs)
    return str(save_akcr(folder, model))
