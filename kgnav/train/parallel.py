"""Data-parallel training on the shared loop: one process per share of every update's batch, gradients averaged."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kgnav.errors import LearnerLost
from kgnav.nn.checkpoint import claim_run, read_checkpoint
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
    ray: str | None = None,
) -> dict[str, Any]:
    """Data-parallel :func:`train_loop` in ``spec.processes`` processes; returns the run's summary.

    ``factory(rank, world)`` builds each process's learner (picklable: the processes start fresh), which
    collects its share of every update's batch. After each backward the gradients are averaged over the
    processes (``torch.distributed``: gloo on CPU, NCCL on CUDA with one GPU per process), so every
    process takes the same optimiser step and holds the same weights. This process is rank 0: it shows
    the progress, writes ``log.csv`` (the counts summed over the processes, each logged value averaged)
    and the checkpoints, which keep every process's learner and RNG state, so a resumed run repeats a
    straight one with the same number of processes exactly (tested).

    With ``ray`` (``"local"``: a local cluster; else a cluster's address) the processes of rank 1 and up are
    Ray actors placed by the cluster (one CPU each, or one GPU with ``spec.device`` on CUDA), meeting this
    process at a TCP rendezvous on its node; rank 0 stays here, so the progress, ``log.csv`` and the
    checkpoints are this machine's as without Ray. The run is the same run either way: a run started on
    Ray resumes without it and the other way round, with the same number of processes. On a cluster the
    learners' data must be where each node finds it (``$KGNAV_DATA``).
    """
    world = spec.processes
    if ray is not None and world == 1:
        from kgnav.errors import ConfigError

        raise ConfigError("ray", ray, fix="Ray places the learners of rank 1 and up: train in 2 or more processes")
    if ray is not None:
        folder = claim_run(out, system) if system is not None else Path(out)
        folder.mkdir(parents=True, exist_ok=True)
        return _on_ray(factory, spec, folder, desc, quiet, system, ray)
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
        ctx.Process(target=_child, args=(factory, spec, str(folder), rank, f"file://{rendezvous}", desc, system))
        for rank in range(1, world)
    ]
    for proc in others:
        proc.start()
    try:
        summary = _process(factory, spec, str(folder), 0, f"file://{rendezvous}", desc, quiet, system)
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
    """One process of :func:`train_parallel`; ``rendezvous`` is the process group's ``init_method``."""
    import torch.distributed as dist

    world = spec.processes
    backend = "nccl" if spec.device.startswith("cuda") else "gloo"
    dist.init_process_group(backend, init_method=rendezvous, rank=rank, world_size=world)
    try:
        summary = train_loop(
            factory(rank, world), spec, out, quiet=quiet, desc=desc, group=Group(rank, world), system=system
        )
        dist.barrier()  # every process is done with the group before any takes it down
        return summary
    finally:
        dist.destroy_process_group()


class _Rank:
    """A Ray actor holding one learner process of rank 1 and up (:func:`_on_ray`)."""

    def ready(self, factory: Callable[[int, int], Learner]) -> bool:
        """Whether the factory arrived whole (its classes import on this node): checked before the rendezvous."""
        return callable(factory)

    def run(self, *args: Any) -> bool:
        """:func:`_process` of this rank; True when done."""
        _process(*args)
        return True


def _on_ray(
    factory: Callable[[int, int], Learner],
    spec: LoopSpec,
    folder: Path,
    desc: str,
    quiet: bool,
    system: str | None,
    address: str,
) -> dict[str, Any]:
    """:func:`train_parallel` with ranks 1.. as Ray actors and rank 0 here (a TCP rendezvous on this node).

    Each actor first shows that the learner's factory unpickles there, so a learner that cannot start
    fails the call at once instead of leaving rank 0 waiting at the rendezvous.
    """
    import socket

    from kgnav.cluster import connect_ray

    ray = connect_ray(address, spec.processes)
    host = ray.util.get_node_ip_address()
    with socket.socket() as probe:  # a free port on this node for the rendezvous
        probe.bind((host, 0))
        port = probe.getsockname()[1]
    rendezvous = f"tcp://{host}:{port}"
    gpu = spec.device.startswith("cuda")
    actor = ray.remote(num_cpus=0 if gpu else 1, num_gpus=1 if gpu else 0, max_restarts=0)(_Rank)
    ranks = [actor.remote() for _ in range(1, spec.processes)]
    try:
        ray.get([r.ready.remote(factory) for r in ranks])
        runs = [
            r.run.remote(factory, spec, str(folder), rank, rendezvous, desc, True, system)
            for rank, r in enumerate(ranks, start=1)
        ]
        try:
            summary = _process(factory, spec, str(folder), 0, rendezvous, desc, quiet, system)
        except RuntimeError as lost:  # gloo / NCCL: a peer went away mid-collective
            done, _ = ray.wait(runs, num_returns=len(runs), timeout=10.0)
            for rank, ref in enumerate(runs, start=1):
                if ref in done:
                    try:
                        ray.get(ref)
                    except Exception as error:
                        raise LearnerLost(str(folder), rank, _saved_iteration(folder), type(error).__name__) from lost
            raise
        ray.get(runs)  # a learner's error is raised here, with its traceback
        return summary
    finally:
        for r in ranks:
            ray.kill(r)


def _saved_iteration(folder: Path) -> int:
    """The update of the run's last complete checkpoint (0: none yet)."""
    state = folder / "state.pt"
    return int(read_checkpoint(state)["state"]["iteration"]) if state.is_file() else 0
