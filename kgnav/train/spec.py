"""The shared loop's vocabulary: the budget (:class:`LoopSpec`), the learner and its update, the process group."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Any, Protocol

from torch import Tensor, nn
from tqdm.auto import tqdm

from kgnav.errors import ConfigError

__all__ = ["BASE_COLUMNS", "Group", "Learner", "LoopSpec", "Update", "announce", "rank_device"]


BASE_COLUMNS = ("iteration", "phase", "elapsed_s", "env_steps", "episodes", "loss")


@dataclass(frozen=True)
class LoopSpec:
    """How long and where to train.

    Attributes:
        iterations: The budget in updates (the same for every variant of a comparison).
        minutes: A wall-clock cap on training time (``None``: none); resuming adds to the saved time.
        seed: Seed of the model, the data order and every sampled action.
        checkpoint_every: Updates between checkpoints.
        device: ``"cpu"`` or ``"cuda"`` (``"cuda:1"``, ...).
        threads: torch's intra-op threads on CPU (``None``: torch's default, one per core).
        clip: Gradient-norm clip (``None``: off).
        lr: Learning rate of the default optimiser (AdamW).
        lr_end: Decay every learning rate linearly to ``lr_end`` times its start over the budget (1: constant).
            Set from the update's index before each step (a resumed run keeps its schedule; ``extend`` lays
            the rest of it over the new budget).
        weight_decay: Its weight decay.
        pause_at: Stop this call after that many updates (a checkpoint is written); the budget still sets
            the schedule, and calling again resumes it as if it had never stopped.
        processes: Data-parallel processes (:func:`train_parallel`): each collects its share of every
            update's batch, the gradients are averaged over them and every process takes the same step.
        extend: Resuming with a larger ``iterations`` than the run's grows its budget (the schedule's
            phases are laid over the new budget from here on); without it a different budget is refused.
        snapshot_every: Keep the weights every that many updates as ``snapshots/weights-<update>.safetensors``
            (``None``: none): the points of a learning curve that an evaluation draws afterwards.
    """

    iterations: int = 200
    minutes: float | None = None
    seed: int = 0
    checkpoint_every: int = 25
    device: str = "cpu"
    threads: int | None = None
    clip: float | None = 5.0
    lr: float = 3e-4
    lr_end: float = 1.0
    weight_decay: float = 0.01
    pause_at: int | None = None
    processes: int = 1
    extend: bool = False
    snapshot_every: int | None = None

    def __post_init__(self) -> None:
        if self.processes < 1:
            raise ConfigError("processes", self.processes, fix="1 (this process) or more data-parallel processes")
        if self.iterations < 0:
            raise ConfigError("iterations", self.iterations, fix="a budget of 0 or more updates")
        if self.minutes is not None and not self.minutes > 0:
            raise ConfigError("minutes", self.minutes, fix="a positive cap, or none")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError("lr", self.lr, fix="a positive, finite learning rate (e.g. 3e-4)")
        if not (math.isfinite(self.lr_end) and 0.0 <= self.lr_end <= 1.0):
            raise ConfigError("lr_end", self.lr_end, fix="a factor in [0, 1] (1: a constant learning rate)")
        if self.threads is not None and self.threads < 1:
            raise ConfigError("threads", self.threads, fix="1 or more torch threads (or none: torch's default)")
        if self.snapshot_every is not None and self.snapshot_every < 1:
            raise ConfigError("snapshot_every", self.snapshot_every, fix="1 or more updates, or none")
        if self.checkpoint_every < 1:
            raise ConfigError("checkpoint_every", self.checkpoint_every, fix="checkpoint every 1 or more updates")


@dataclass
class Update:
    """One update's loss and what to log.

    Attributes:
        loss: The scalar to minimise (``None``: nothing to learn from this batch, no optimiser step).
        logs: Logged values by column name (``nan`` where a term did not occur).
        env_steps: Environment steps taken to collect the batch.
        episodes: Episodes started for it.
    """

    loss: Tensor | None
    logs: dict[str, float] = field(default_factory=dict)
    env_steps: int = 0
    episodes: int = 0


class Learner(Protocol):
    """A learned system on the shared loop."""

    @property
    def model(self) -> nn.Module:
        """The network whose parameters the loop optimises."""

    @property
    def columns(self) -> tuple[str, ...]:
        """The logged columns, in order."""

    def phase(self, iteration: int, budget: int) -> str:
        """The name of the training phase at ``iteration`` of ``budget`` (logged; e.g. ``"il+aux"``)."""

    def update(self, iteration: int, phase: str) -> Update:
        """Collect one batch and return its loss (the loop steps the optimiser)."""

    def config(self) -> dict[str, Any]:
        """What defines the run (a resumed run must match it)."""

    def state_dict(self) -> dict[str, Any]:
        """The learner's own state to checkpoint (data cursor, RNG), beside the model's."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""


def _learner_meta(learner: Learner) -> dict[str, Any]:
    """What a learner adds to its weights' header for its loader (an optional ``metadata()`` method)."""
    extra = getattr(learner, "metadata", None)
    return dict(extra()) if callable(extra) else {}


def announce(desc: str, what: str, quiet: bool = False) -> None:
    """Say on stderr what a phase without a progress bar is doing (setting up envs, rendering, encoding)."""
    if not quiet:
        tqdm.write(f"{desc}: {what} ...", file=sys.stderr)


def _format(value: float) -> str:
    return "nan" if isinstance(value, float) and math.isnan(value) else f"{value:.4f}"


@dataclass(frozen=True)
class Group:
    """This process's place among :func:`train_parallel`'s processes (a ``torch.distributed`` group)."""

    rank: int
    world: int


def rank_device(device: str, rank: int, world: int) -> str:
    """The device of process ``rank``: ``"cuda"`` means one GPU per process (``cuda:rank``) when ``world > 1``."""
    return f"cuda:{rank}" if world > 1 and device == "cuda" else device
