"""SMCN's tiny task: memorise the completion of the 20 local maps of two short walks in two houses."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from kgnav.systems import Probe, Verdict

__all__ = ["probe"]

ITERATIONS, LR = 100, 3e-3
"""The budget: 100 updates at lr 3e-3 bring the loss to 0.33 of its start in 35-38 s on one core; 150 at the
training default 1e-3 reached 0.495, just inside the bound, in 54 s (up to 54 s in CI, against the 60 s a
case may take); 100 at 2e-3 reach 0.46."""
FRACTION = 0.5
"""The probe's bound: the last 10 updates' mean loss at most this fraction of the first 10's."""


def _run() -> Any:
    from kgnav.systems.smcn.learner import SMCNRun
    from kgnav.systems.smcn.model import SMCNConfig

    model = SMCNConfig(width=8, blocks=1)
    return SMCNRun(model=model, train_houses=2, walks=1, steps=14, batch=8, category_houses=2, lr=LR)


def _solve(folder: Path) -> Verdict:
    from kgnav.systems.smcn.learner import train_smcn

    train_smcn(_run(), folder, iterations=ITERATIONS, quiet=True, threads=1)
    with (folder / "log.csv").open() as fh:
        losses = [float(row["loss"]) for row in csv.DictReader(fh)]
    first, last = sum(losses[:10]) / 10, sum(losses[-10:]) / 10
    return Verdict(
        f"training loss after {ITERATIONS} updates over its first updates'", last / first, FRACTION, higher=False
    )


def _learners() -> list[tuple[str, Any, int]]:
    from kgnav.envs.completion import CompletionCategories, completion_samples
    from kgnav.envs.objectnav_tasks import ObjectNavTasks
    from kgnav.systems.smcn.learner import SMCNLearner

    run = _run()
    tasks = ObjectNavTasks(seed=run.data_seed)
    categories = CompletionCategories.from_houses(tasks, range(2), k=run.model.classes)
    inputs, targets = completion_samples(tasks, range(2), categories, walks=1, steps=8, seed=0)
    return [("smcn", SMCNLearner(run, inputs, targets, categories, "cpu", 2, 0), 2)]


def probe() -> Probe:
    """See the module docstring."""
    return Probe(f"20 completion samples of 2 houses, width 8, {ITERATIONS} updates at lr {LR:g}", _solve, _learners)
