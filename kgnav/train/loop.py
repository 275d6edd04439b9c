"""The training loop every learned system shares: budgets, one optimiser step per update, logs, checkpoints.

A system plugs in a :class:`Learner`: it owns its model and, for each update, collects data (batched
rollouts over a :class:`~kgnav.envs.vector.NavVectorEnv`, single-step samples, replay) and returns the
loss to minimise with its parts. :func:`train_loop` does the rest, the same for every system:

- budgets in iterations (updates), with wall-clock minutes only as a cap;
- AdamW (or the learner's optimiser), gradient clipping, an optional device;
- ``log.csv``: one row per update with ``iteration, phase, elapsed_s, env_steps, episodes``, the loss and
  the learner's logged columns; ``config.json``; tqdm progress (``quiet`` turns it off);
- the run folder of :mod:`kgnav.nn.checkpoint`: ``weights.safetensors`` (the model) and ``state.pt`` (the
  optimiser, every RNG state and the learner's own state), atomically replaced every ``checkpoint_every``
  updates and at the end, so that a resumed run repeats a straight run exactly (tested); ``COMPLETE`` once
  the budget is trained;
- a resumed run must repeat the configuration and the budget (``extend``: grow the budget); a run that the
  wall-clock cap cuts says so, on stderr and in its summary.

The batched rollouts the learners collect with (:func:`~kgnav.envs.rollout.run_episodes`) live below both
training and evaluation, in :mod:`kgnav.envs.rollout`.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import random
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

from kgnav.errors import ConfigError
from kgnav.nn.checkpoint import (
    COMPLETE,
    STATE,
    WEIGHTS,
    claim_run,
    mark_complete,
    read_checkpoint,
    read_weights,
    save_checkpoint,
    save_weights,
    write_atomic,
)

__all__ = [
    "Group",
    "Learner",
    "LoopSpec",
    "Update",
    "announce",
    "rank_device",
    "train_loop",
    "train_parallel",
]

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


def train_loop(
    learner: Learner,
    spec: LoopSpec,
    out: str | Path,
    *,
    optimizer: torch.optim.Optimizer | None = None,
    quiet: bool = False,
    desc: str = "train",
    group: Group | None = None,
    system: str | None = None,
) -> dict[str, Any]:
    """Train (or resume) ``learner`` into folder ``out``; returns a summary of the run.

    Args:
        learner: The system (its model is moved to ``spec.device``).
        spec: Budget, seed, device.
        out: Run folder (``config.json``, ``weights.safetensors``, ``state.pt``, ``log.csv``, ``COMPLETE``).
        optimizer: Overrides the default AdamW over the model's parameters.
        quiet: No progress bar.
        desc: The progress bar's label.
        group: This process's rank among ``spec.processes`` (set by :func:`train_parallel`; ``None``: one
            process).
        system: The system's registry name, recorded in ``config.json`` and the checkpoint (a loader of
            another system refuses the run, and so does a later ``train`` of another system into ``out``).

    Raises:
        ConfigError: If ``out`` is a file, holds another system's run or a checkpoint of another
            configuration, or ``spec.processes > 1`` without a group (use :func:`train_parallel`).
    """
    if group is None and spec.processes > 1:
        raise ConfigError("processes", spec.processes, fix="train in several processes with train_parallel")
    rank, world = (0, 1) if group is None else (group.rank, group.world)
    lead = rank == 0  # writes the log, the config and the checkpoints
    device = rank_device(spec.device, rank, world)
    folder = claim_run(out, system) if system is not None else Path(out)
    if folder.exists() and not folder.is_dir():
        raise ConfigError("out", str(folder), fix="a folder for the run (this is a file)")
    folder.mkdir(parents=True, exist_ok=True)
    if spec.threads is not None and device == "cpu":
        torch.set_num_threads(spec.threads)
    learner.model.to(device)
    opt = optimizer or torch.optim.AdamW(learner.model.parameters(), lr=spec.lr, weight_decay=spec.weight_decay)
    config = {"system": system, "kgnav": _version(), "learner": learner.config(), "loop": asdict(spec)}
    ckpt = folder / STATE
    state: dict[str, Any] = {"iteration": 0, "elapsed": 0.0, "env_steps": 0, "episodes": 0}
    if ckpt.is_file():
        saved = read_checkpoint(ckpt, what="run state", device=device)
        _check_resume(folder, saved, config, spec)
        weights, meta = read_weights(folder, what="run weights", device=device, allow_partial=True)
        if meta.get("iteration") != saved["state"]["iteration"]:
            raise ConfigError(
                "out",
                str(folder),
                fix=f"a new folder: its weights (update {meta.get('iteration')}) and state (update "
                f"{saved['state']['iteration']}) differ, as a crash while saving leaves them",
            )
        learner.model.load_state_dict(weights)
        opt.load_state_dict(saved["optimizer"])
        learner.load_state_dict(saved["learners"][rank] if group else saved["learner"])
        _set_rng(saved["rngs"][rank] if group else saved["rng"])
        state = saved["state"]
        note = getattr(learner, "resume_note", None)
        if lead and callable(note) and state["iteration"] < spec.iterations:
            print(f"{desc}: resumed at update {state['iteration']}; {note()}", file=sys.stderr)
    elif group is not None:  # every process starts from the lead's weights
        for tensor in learner.model.state_dict().values():
            torch.distributed.broadcast(tensor, 0)
    if lead:
        text = json.dumps(config, indent=2, default=str).encode()
        write_atomic(folder / "config.json", lambda fh: fh.write(text))
        if state["iteration"] < spec.iterations:  # more to train: the run is incomplete until the end
            (folder / COMPLETE).unlink(missing_ok=True)
        elif state["iteration"]:
            print(
                f"{desc}: {folder} is complete ({state['iteration']} updates): nothing to train "
                f"(--iterations N --extend grows its budget)",
                file=sys.stderr,
            )
    log_path = folder / "log.csv"
    new_log = state["iteration"] == 0 or not log_path.is_file()
    columns = list(BASE_COLUMNS) + list(learner.columns)
    cap = None if spec.minutes is None else spec.minutes * 60.0
    bar = tqdm(total=spec.iterations, initial=state["iteration"], disable=quiet or not lead, desc=desc, unit="it")
    with contextlib.ExitStack() as stack:
        writer = None
        fh = None
        if lead:
            fh = stack.enter_context(log_path.open("w" if new_log else "a", newline=""))
            writer = csv.writer(fh)
            if new_log:
                writer.writerow(columns)
        start_elapsed, t0 = state["elapsed"], time.perf_counter()
        cut: str | None = None
        end = spec.iterations if spec.pause_at is None else min(spec.iterations, spec.pause_at)
        while state["iteration"] < end:
            over = cap is not None and start_elapsed + time.perf_counter() - t0 >= cap
            if group is not None:  # the lead's clock decides for every process
                flag = torch.tensor([float(over and lead)], dtype=torch.float64)
                torch.distributed.all_reduce(flag)
                over = bool(flag.item())
            if over:
                cut = (
                    f"--minutes {spec.minutes:g} cut the run at update {state['iteration']} of its "
                    f"{spec.iterations}: it is incomplete (run the same command again to finish it)"
                )
                if lead:
                    print(f"{desc}: {cut}", file=sys.stderr)
                break
            phase = learner.phase(state["iteration"], spec.iterations)
            update = learner.update(state["iteration"], phase)
            opt.zero_grad()
            if update.loss is not None:
                update.loss.backward()  # type: ignore[no-untyped-call]
            logs = {c: update.logs.get(c, float("nan")) for c in learner.columns}
            loss, env_steps, episodes = (
                float("nan") if update.loss is None else float(update.loss.detach()),
                update.env_steps,
                update.episodes,
            )
            stepped = update.loss is not None
            if group is not None:
                stepped, loss, env_steps, episodes, logs = _all_reduce(
                    learner.model, stepped, loss, env_steps, episodes, logs
                )
            if stepped:
                if spec.clip is not None:
                    torch.nn.utils.clip_grad_norm_(learner.model.parameters(), spec.clip)
                opt.step()
            state["iteration"] += 1
            state["elapsed"] = start_elapsed + time.perf_counter() - t0
            state["env_steps"] += env_steps
            state["episodes"] += episodes
            if writer is not None:
                row = [state["iteration"], phase, f"{state['elapsed']:.2f}", state["env_steps"], state["episodes"]]
                writer.writerow([*row, _format(loss), *[_format(logs[c]) for c in learner.columns]])
                if fh is not None:
                    fh.flush()  # a reader (a curve, tail -f) sees every update as it lands
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.3f}", refresh=False)
            if lead and spec.snapshot_every and state["iteration"] % spec.snapshot_every == 0:
                _snapshot(folder, learner, config, state, spec)
            if state["iteration"] % spec.checkpoint_every == 0:
                _checkpoint(folder, learner, opt, config, state, spec, group)
    bar.close()
    _checkpoint(folder, learner, opt, config, state, spec, group)
    complete = state["iteration"] >= spec.iterations
    if complete and lead:
        mark_complete(folder, {"iterations": state["iteration"], "elapsed_s": round(state["elapsed"], 2)})
    summary = {
        "iterations": state["iteration"],
        "budget": spec.iterations,
        "complete": complete,
        "elapsed_s": state["elapsed"],
        "env_steps": state["env_steps"],
        "episodes": state["episodes"],
        "checkpoint": str(folder),
    }
    if cut is not None:
        summary["cut"] = cut
    return summary


def _check_resume(folder: Path, saved: dict[str, Any], config: dict[str, Any], spec: LoopSpec) -> None:
    """Refuse a resume whose configuration or budget differs from the run's (``spec.extend`` grows it)."""
    if saved.get("run") != _comparable(config):
        mine, theirs = _comparable(config), saved.get("run") or {}
        differs = sorted(_differences(theirs, mine))[:4]
        raise ConfigError(
            "config",
            f"differs from the run's in {', '.join(differs) or 'its layout'}",
            fix=f"use a new --out, or the configuration saved in {folder / 'config.json'}",
        )
    budget = int(saved.get("budget", spec.iterations))
    reached = int(saved.get("state", {}).get("iteration", 0))
    if spec.iterations == budget:
        return
    if spec.extend and spec.iterations > budget:
        return
    if spec.extend:
        fix = f"--extend grows a budget: give more than {budget} updates"
    else:
        fix = (
            f"the run's budget is {budget} updates ({reached} done): resume with --iterations {budget}, or "
            f"--iterations {spec.iterations} --extend to grow it"
        )
    raise ConfigError("iterations", spec.iterations, fix=fix)


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """The dotted paths where two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{prefix}{k}.")]
    return [] if a == b else [prefix.rstrip(".") or "the whole"]


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("kgnav")
    except PackageNotFoundError:  # pragma: no cover - run from a source tree that was never installed
        return "unknown"


def _all_reduce(
    model: nn.Module, has_loss: bool, loss: float, env_steps: int, episodes: int, logs: dict[str, float]
) -> tuple[bool, float, int, int, dict[str, float]]:
    """Average the gradients over the processes that had a loss; sum the counts; average each log.

    A parameter without a gradient here counts as zeros (another process's batch may reach it). The
    gradient is the mean of the processes' gradients (DistributedDataParallel's rule), so with equal
    shares of a batch it is the gradient of the mean of their losses.
    """
    params = [q for q in model.parameters() if q.requires_grad]
    flat = torch.cat([(q.grad if q.grad is not None else torch.zeros_like(q)).reshape(-1) for q in params])
    torch.distributed.all_reduce(flat)
    values = [float(has_loss), loss if has_loss else 0.0, float(env_steps), float(episodes)]
    for v in logs.values():
        values += [0.0, 0.0] if math.isnan(v) else [v, 1.0]
    totals = torch.tensor(values, dtype=torch.float64)
    torch.distributed.all_reduce(totals)
    t = totals.tolist()
    with_loss = round(t[0])
    if with_loss:
        flat /= with_loss
        offset = 0
        for q in params:
            q.grad = flat[offset : offset + q.numel()].view_as(q)  # views of the one reduced buffer
            offset += q.numel()
    merged = {c: t[4 + 2 * k] / t[5 + 2 * k] if t[5 + 2 * k] else float("nan") for k, c in enumerate(logs)}
    loss = t[1] / with_loss if with_loss else float("nan")
    return with_loss > 0, loss, round(t[2]), round(t[3]), merged


def train_parallel(
    factory: Callable[[int, int], Learner],
    spec: LoopSpec,
    out: str | Path,
    *,
    quiet: bool = False,
    desc: str = "train",
    system: str | None = None,
) -> dict[str, Any]:
    """Data-parallel :func:`train_loop` in ``spec.processes`` processes; returns the run's summary.

    ``factory(rank, world)`` builds each process's learner (picklable: the processes start fresh), which
    collects its share of every update's batch. After each backward the gradients are averaged over the
    processes (``torch.distributed``: gloo on CPU, NCCL on CUDA with one GPU per process), so every
    process takes the same optimiser step and holds the same weights. This process is rank 0: it shows
    the progress, writes ``log.csv`` (the counts summed over the processes, each logged value averaged)
    and the checkpoints, which keep every process's learner and RNG state, so a resumed run repeats a
    straight one with the same number of processes exactly (tested).
    """
    world = spec.processes
    if world == 1:
        if system is not None:
            claim_run(out, system)  # before the setup, not after it
        announce(desc, "setting up the environments and the model", quiet)
        return train_loop(factory(0, 1), spec, out, quiet=quiet, desc=desc, system=system)
    import multiprocessing as mp

    folder = claim_run(out, system) if system is not None else Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    rendezvous = folder / ".processes"
    rendezvous.unlink(missing_ok=True)
    ctx = mp.get_context("spawn")
    others = [
        ctx.Process(target=_child, args=(factory, spec, str(folder), rank, str(rendezvous), desc, system))
        for rank in range(1, world)
    ]
    for proc in others:
        proc.start()
    try:
        summary = _process(factory, spec, str(folder), 0, str(rendezvous), desc, quiet, system)
    except BaseException:
        for proc in others:
            proc.terminate()
        raise
    finally:
        for proc in others:
            proc.join()
        rendezvous.unlink(missing_ok=True)
    failed = [proc.exitcode for proc in others if proc.exitcode != 0]
    if failed:
        raise RuntimeError(f"a training process exited with code {failed[0]}; its traceback is above")
    return summary


def _child(
    factory: Callable[[int, int], Learner],
    spec: LoopSpec,
    out: str,
    rank: int,
    rendezvous: str,
    desc: str,
    system: str | None = None,
) -> None:
    """A process of rank > 0: :func:`_process`, then out without the interpreter's teardown.

    The teardown of a process that used a gloo group can abort in C++ ("terminate called without an
    active exception", about 1 run in 80 here) after all of its work is done; so the process reports
    its outcome by its exit code and leaves at once.
    """
    import os
    import traceback

    code = 0
    try:
        _process(factory, spec, out, rank, rendezvous, desc, True, system)
    except BaseException:
        traceback.print_exc()
        code = 1
    from multiprocessing import util

    # what a forked child runs before its os._exit: the finalizers, its semaphores released
    util._exit_function()  # type: ignore[attr-defined]
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _process(
    factory: Callable[[int, int], Learner],
    spec: LoopSpec,
    out: str,
    rank: int,
    rendezvous: str,
    desc: str,
    quiet: bool,
    system: str | None = None,
) -> dict[str, Any]:
    """One process of :func:`train_parallel`."""
    import torch.distributed as dist

    world = spec.processes
    backend = "nccl" if spec.device.startswith("cuda") else "gloo"
    dist.init_process_group(backend, init_method=f"file://{rendezvous}", rank=rank, world_size=world)
    try:
        summary = train_loop(
            factory(rank, world), spec, out, quiet=quiet, desc=desc, group=Group(rank, world), system=system
        )
        dist.barrier()  # every process is done with the group before any takes it down
        return summary
    finally:
        dist.destroy_process_group()


def _comparable(config: dict[str, Any]) -> dict[str, Any]:
    """The configuration a resumed run must repeat (the budget and the cap may grow)."""
    free = ("iterations", "minutes", "checkpoint_every", "pause_at", "extend", "snapshot_every")
    loop = {k: v for k, v in config["loop"].items() if k not in free}
    if loop.get("processes") == 1:  # the default: runs saved before the option existed resume
        del loop["processes"]
    return json.loads(json.dumps({"learner": config["learner"], "loop": loop}, default=str))  # type: ignore[no-any-return]


def _rng_state() -> dict[str, Any]:
    saved: Any = np.random.get_state()  # noqa: NPY002  (the global generator third-party code may draw from)
    name, keys, pos, has_gauss, cached = saved
    legacy = (name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached)  # weights_only loads it
    out: dict[str, Any] = {"torch": torch.get_rng_state(), "python": random.getstate(), "numpy": legacy}
    if torch.cuda.is_available():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def _set_rng(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))  # noqa: NPY002
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _weights_meta(learner: Learner, config: dict[str, Any], state: dict[str, Any], spec: LoopSpec) -> dict[str, Any]:
    """The header of a run's weights: what its loader needs (:mod:`kgnav.nn.checkpoint`)."""
    return {
        "system": config["system"],
        "kgnav": config["kgnav"],
        "config": config["learner"].get("model", {}),
        "run": _comparable(config),
        "iteration": state["iteration"],
        "budget": spec.iterations,
        **_learner_meta(learner),
    }


def _snapshot(folder: Path, learner: Learner, config: dict[str, Any], state: dict[str, Any], spec: LoopSpec) -> None:
    """The weights at this update, kept beside the run (``snapshots/``) for a learning curve."""
    (folder / "snapshots").mkdir(exist_ok=True)
    path = folder / "snapshots" / f"weights-{state['iteration']:06d}.safetensors"
    own = getattr(learner, "snapshot_state", None)  # a learner whose planner loads more than its model
    tensors = own() if callable(own) else learner.model.state_dict()
    save_weights(path, tensors, _weights_meta(learner, config, state, spec))


def _checkpoint(
    folder: Path,
    learner: Learner,
    opt: torch.optim.Optimizer,
    config: dict[str, Any],
    state: dict[str, Any],
    spec: LoopSpec,
    group: Group | None = None,
) -> None:
    mine, rng = learner.state_dict(), _rng_state()
    extra: dict[str, Any] = {}
    if group is not None:  # every process's own state, gathered by the lead
        every: list[Any] = [None] * group.world
        torch.distributed.all_gather_object(every, (mine, rng))
        if group.rank != 0:
            return
        extra = {"learners": [e[0] for e in every], "rngs": [e[1] for e in every]}
    run = _comparable(config)
    meta = _weights_meta(learner, config, state, spec)
    save_weights(folder / WEIGHTS, learner.model.state_dict(), meta)  # first: state.pt commits the update
    save_checkpoint(
        folder / STATE,
        {
            "system": config["system"],
            "optimizer": opt.state_dict(),
            "run": run,
            "budget": spec.iterations,
            "learner": mine,
            "state": dict(state),
            "rng": rng,
            **extra,
        },
    )
