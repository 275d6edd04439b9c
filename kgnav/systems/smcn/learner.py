"""Training HSPNav's semantic map completion network (Sec. III-B) on the shared loop, and its table.

Data (:mod:`kgnav.envs.completion`): ``train_houses`` objectnav houses of seed ``data_seed`` give
houses × walks × (steps − 4) samples (500 × 5 × 20 = 50,000 by default); the test houses are those of
another seed (``test_seed``), never seen in training and never used to choose anything. The loss is
SSCNav's: cross-entropy over every cell whose truth is known (``IGNORE`` outside the house), Adam with
SSCNav's polynomial decay ``lr · (1 − i / I)^0.9``. Batches are drawn without replacement from a seeded
permutation of the samples, epoch after epoch.

:func:`~kgnav.systems.smcn.evaluate.completion_table` scores a trained network against the two baselines
on the test houses: accuracy and mean IoU (over the K categories, dataset-wide confusion) on the cells
the input did not observe, and on all cells of the crop.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from kgnav.envs.completion import IGNORE, CompletionCategories, completion_samples
from kgnav.envs.objectnav_tasks import ObjectNavTasks
from kgnav.errors import ConfigError
from kgnav.nn.checkpoint import claim_run
from kgnav.systems.common import Run, project
from kgnav.systems.smcn.model import SMCN, SMCNConfig, one_hot_map
from kgnav.train.loop import train_loop
from kgnav.train.spec import LoopSpec, Update

if TYPE_CHECKING:
    from .config import Config

__all__ = ["SMCNLearner", "SMCNRun", "class_weights", "train", "train_smcn"]

POLY_POWER = 0.9
"""SSCNav ``train_cmplt.py``: the learning rate decays as (1 − i / I)^0.9."""


@dataclass(frozen=True)
class SMCNRun:
    """A completion training run.

    Attributes:
        model: The network (``classes`` is set from the categories).
        train_houses: Training houses (objectnav houses 0 .. n − 1 of ``data_seed``).
        walks: Random walks per house; ``steps`` frames each (a sample per frame from the 5th on).
        batch: Samples per update.
        lr: Adam's initial learning rate.
        data_seed: Seed of the training houses and walks.
        test_seed: Seed of the test houses (held out).
        category_houses: Training houses whose object counts pick the categories.
        class_weight: ``"sqrt"``: the cross-entropy weighs category c by f_c^-1/2 (f_c its share of the
            training cells, scaled so that a cell weighs 1 on average), as SSCNav weighs its classes
            (its config lists per-class weights; floor is 91 % of the cells here); ``"none"``: unweighted.
    """

    model: SMCNConfig = field(default_factory=SMCNConfig)
    train_houses: int = 500
    walks: int = 5
    steps: int = 24
    batch: int = 32
    lr: float = 1e-3
    data_seed: int = 0
    test_seed: int = 1
    category_houses: int = 100
    class_weight: Literal["sqrt", "none"] = "sqrt"

    def __post_init__(self) -> None:
        if self.class_weight not in ("sqrt", "none"):
            raise ConfigError("class_weight", self.class_weight, fix="'sqrt' or 'none'")
        for name in ("train_houses", "walks", "batch", "category_houses"):
            if getattr(self, name) < 1:
                raise ConfigError(name, getattr(self, name), fix="1 or more")
        if self.steps < 6:
            raise ConfigError("steps", self.steps, fix="6 or more frames per walk (samples start at the 5th)")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError("lr", self.lr, fix="a positive, finite learning rate")


CHANNELS_LAST_MIN_WIDTH = 8
"""Narrowest network trained in oneDNN's channels-last layout on CPU. Its AVX2 1 × 1 strided convolution
corrupts memory in the backward pass with 2-5 input channels (seen as hangs, aborts and segmentation
faults on an AVX2-only CPU: SMCN's stride-2 shortcut at width 4); narrower networks train in the
standard layout."""


class SMCNLearner:
    """The completion network on the shared loop (one supervised batch per update)."""

    columns = ("lr", "unobserved_acc")

    def __init__(
        self,
        run: SMCNRun,
        inputs: np.ndarray,
        targets: np.ndarray,
        categories: CompletionCategories,
        device: str,
        budget: int,
        seed: int,
    ) -> None:
        self.run, self.inputs, self.targets, self.categories = run, inputs, targets, categories
        self.device, self.budget = device, budget
        self.net = SMCN(run.model)
        self.channels_last = device == "cpu" and run.model.width >= CHANNELS_LAST_MIN_WIDTH
        if self.channels_last:
            self.net = self.net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # mkldnn's layout
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=run.lr)
        self.rng = np.random.default_rng([seed, 0x534D434E])
        self.order = self.rng.permutation(len(inputs))
        self.cursor = 0
        self.weight = class_weights(targets, run.model.classes, run.class_weight).to(device)

    @property
    def model(self) -> nn.Module:
        """The network."""
        return self.net

    def phase(self, iteration: int, budget: int) -> str:
        """One phase: supervised completion."""
        return "completion"

    def update(self, iteration: int, phase: str) -> Update:
        """One batch's cross-entropy, at the decayed learning rate."""
        lr = self.run.lr * (1.0 - iteration / max(1, self.budget)) ** POLY_POWER
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        if self.cursor + self.run.batch > len(self.order):
            self.order, self.cursor = self.rng.permutation(len(self.inputs)), 0
        idx = np.sort(self.order[self.cursor : self.cursor + self.run.batch])
        self.cursor += self.run.batch
        x = torch.from_numpy(self.inputs[idx]).to(self.device)
        y = torch.from_numpy(self.targets[idx]).to(self.device).long()
        one_hot = one_hot_map(x, self.categories.unknown)
        if self.channels_last:
            one_hot = one_hot.contiguous(memory_format=torch.channels_last)
        elif self.device == "cpu":  # one_hot_map's strides are channels-last ones: they would pick that kernel too
            one_hot = one_hot.contiguous()
        logits = self.net(one_hot)
        loss = F.cross_entropy(logits, y, weight=self.weight, ignore_index=IGNORE)
        with torch.no_grad():
            missing = (x == self.categories.unknown) & (y != IGNORE)
            acc = (logits.argmax(1)[missing] == y[missing]).float().mean() if missing.any() else torch.tensor(0.0)
        return Update(loss, {"lr": lr, "unobserved_acc": float(acc)}, episodes=self.run.batch)

    def config(self) -> dict[str, Any]:
        """The network, the data and the categories."""
        return {
            "model": asdict(self.run.model),
            "run": {k: v for k, v in asdict(self.run).items() if k != "model"},
            "categories": list(self.categories.names),
        }

    def state_dict(self) -> dict[str, Any]:
        """The data order and cursor."""
        return {"order": self.order.tolist(), "cursor": self.cursor, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.order, self.cursor = np.asarray(state["order"]), int(state["cursor"])
        self.rng.bit_generator.state = state["rng"]


def class_weights(targets: np.ndarray, classes: int, how: str = "sqrt") -> torch.Tensor:
    """Per-category loss weights: f_c^-1/2 scaled to a mean of 1 per cell (``"sqrt"``), or ones."""
    if how == "none":
        return torch.ones(classes)
    counts = np.bincount(targets[targets != IGNORE].ravel(), minlength=classes)[:classes].astype(np.float64)
    share = counts / max(1.0, counts.sum())
    w = np.where(share > 0, 1.0 / np.sqrt(np.maximum(share, 1e-12)), 0.0)
    w /= max(1e-12, float((share * w).sum()))
    w[share == 0] = 1.0  # a category no training cell has (its weight never counts)
    return torch.tensor(w, dtype=torch.float32)


def train_smcn(
    run: SMCNRun,
    out: str | Path,
    iterations: int = 1500,
    seed: int = 0,
    device: str = "cpu",
    minutes: float | None = None,
    quiet: bool = False,
    extend: bool = False,
    snapshot_every: int | None = None,
    threads: int | None = None,
) -> dict[str, Any]:
    """Generate the training samples, train for ``iterations`` updates into ``out``; returns the summary.

    ``out`` gets the loop's run folder (:mod:`kgnav.nn.checkpoint`) and ``data.json``
    (sample counts and how long generating them took).
    """
    import time

    folder = claim_run(out, "smcn")
    folder.mkdir(parents=True, exist_ok=True)
    tasks = ObjectNavTasks(seed=run.data_seed)
    categories = CompletionCategories.from_houses(
        tasks, range(min(run.category_houses, run.train_houses)), k=run.model.classes
    )
    t0 = time.perf_counter()
    inputs, targets = completion_samples(
        tasks, range(run.train_houses), categories, walks=run.walks, steps=run.steps, seed=run.data_seed, quiet=quiet
    )
    generated = time.perf_counter() - t0
    (folder / "data.json").write_text(
        json.dumps(
            {
                "samples": len(inputs),
                "houses": run.train_houses,
                "seconds": round(generated, 1),
                "observed_fraction": float((inputs != categories.unknown).mean()),
            },
            indent=2,
        )
    )
    torch.manual_seed(seed)
    learner = SMCNLearner(run, inputs, targets, categories, device, iterations, seed)
    spec = LoopSpec(
        iterations=iterations,
        minutes=minutes,
        extend=extend,
        snapshot_every=snapshot_every,
        seed=seed,
        device=device,
        lr=run.lr,
        clip=None,
        threads=threads,
        checkpoint_every=100,
    )
    summary = train_loop(learner, spec, folder, optimizer=learner.optimizer, quiet=quiet, desc="smcn", system="smcn")
    summary["data_seconds"] = generated
    return summary


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) the SMCN into ``out``; then, with ``config.eval``, score it on held-out houses."""
    from .evaluate import completion_table

    run = Run(Path(out), train_smcn(project(config, SMCNRun), out, **config.loop_options()))
    if config.eval:
        table = completion_table(
            out, test_houses=config.test_houses, device=config.device, allow_partial=not run.complete
        )
        run.evaluation["test"] = table
        print(
            f"held-out houses: {table['test_houses']} ({table['samples']} samples, "
            f"{100 * table['observed_fraction']:.1f} % of cells observed)"
        )
        print(f"{'method':>22}  unobserved acc  unobserved mIoU  all acc  all mIoU")
        for r in table["rows"]:
            print(
                f"{r['method']:>22}  {100 * r['unobserved_acc']:14.1f}  {100 * r['unobserved_miou']:15.1f}"
                f"  {100 * r['all_acc']:7.1f}  {100 * r['all_miou']:8.1f}"
            )
    return run
