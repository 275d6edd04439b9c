"""Data-parallel training on the shared loop: one process per share of every update's batch, gradients averaged."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kgnav.nn.checkpoint import (
    claim_run,
)
from kgnav.train.loop import train_loop
from kgnav.train.spec import Group, Learner, LoopSpec, announce

__all__ = ["train_parallel"]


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
