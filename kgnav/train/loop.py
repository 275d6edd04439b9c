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
import io
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm

from kgnav.errors import ConfigError
from kgnav.nn.checkpoint import (
    COMPLETE,
    STATE,
    claim_run,
    mark_complete,
    read_checkpoint,
    read_weights,
    write_atomic,
)
from kgnav.runs import COMMAND
from kgnav.train.resume import _check_resume, _checkpoint, _set_rng, _snapshot, _version
from kgnav.train.spec import BASE_COLUMNS, Group, Learner, LoopSpec, Update, _format, announce, rank_device

__all__ = [
    "Group",
    "Learner",
    "LoopSpec",
    "Update",
    "announce",
    "rank_device",
    "train_loop",
]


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
    for g in opt.param_groups:  # the schedule's start (a resumed optimiser brings its own)
        g.setdefault("initial_lr", g["lr"])
    if lead:
        recorded = config if COMMAND.get() is None else {**config, "command": COMMAND.get()}
        text = json.dumps(recorded, indent=2, default=str).encode()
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
    if lead and not new_log:
        _truncate_log(log_path, state["iteration"])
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
                if spec.lr_end != 1.0:
                    _schedule(opt, state["iteration"], spec)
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


def _schedule(opt: torch.optim.Optimizer, iteration: int, spec: LoopSpec) -> None:
    """Each group's learning rate at update ``iteration``: linear from its start to ``spec.lr_end`` times it."""
    done = min(1.0, iteration / max(1, spec.iterations))
    for g in opt.param_groups:
        g["lr"] = g["initial_lr"] * (1.0 - (1.0 - spec.lr_end) * done)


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


def _truncate_log(path: Path, iteration: int) -> None:
    """Keep ``log.csv``'s rows up to the checkpoint a run resumes from.

    Updates after the last checkpoint are trained again on resume. Their first rows would otherwise stay
    in the log beside the new ones, and every curve would read each of those updates twice.
    """
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    kept = rows[:1] + [r for r in rows[1:] if r and r[0].isdigit() and int(r[0]) <= iteration]
    if len(kept) == len(rows):
        return
    text = io.StringIO()
    csv.writer(text).writerows(kept)
    data = text.getvalue().encode()
    write_atomic(path, lambda out: out.write(data))
