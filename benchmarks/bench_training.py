"""The batched learning engine: AZHP training throughput, batched rollouts, the batched forward.

Side by side in one run, on procedural houses, full AZHP at D_h = 128 (the CPU default):

1. Training throughput, environment steps per second with forward and backward passes included: the
   sequential batch-of-one loop (8 episodes per update played one after another, one forward per decision
   of one episode: ``TrainSpec(lockstep=1)``, what ``kgnav train azhp`` did before the engine) against the
   batched loop (8 and 64 episodes per update in lock-step, one forward per step for the batch), over the
   first ``--iterations`` updates (which generate most houses they meet) and in the steady state of a long
   run (after ``--warmup-episodes``, read from ``log.csv``); then the 64-episode loop data-parallel over
   ``--processes`` processes (``kgnav train azhp --processes 2``). Target: batched ≥ 10× sequential
   (84-90 steps/s before the engine).
2. Batched rollout without backward (evaluation: ``torch.no_grad``, arg-max), 64 episodes in lock-step,
   a slot whose episode ends starting the next (:func:`kgnav.envs.rollout.stream_episodes`), after a warm-up
   pass; then the same episodes again, their houses kept (what evaluation on scans, or a second pass, costs).
   Then the same episodes split over ``--processes`` processes (default 2, one per core) of 64 / 2 slots
   each, one torch thread each: ``kgnav run --planner azhp --lockstep 32 --workers 2``'s split, through
   the slot-agent path (:class:`~kgnav.contract.SlotAgent`). Target: ≥ 3,000 steps/s. The warm-up pass
   counts the matrix products' FLOPs per step, and the rate of the navigator's widest projection is timed
   at the batch's real nodes: the steps/s that the matrix products alone would allow.
3. The batched forward of one learned AZHP decision (features, navigator, SSM, SZP + GZS where zones
   switch, grounding) at B = 64: median ms per call and per episode. Target: ≤ 1 ms per episode.

The threads torch used and the peak resident memory of the process are printed with the tables.

Run: ``python benchmarks/bench_training.py [--iterations 6] [--threads 1] [--processes 2] [--repeats 3]
[--batches 8 64 128]``
"""

from __future__ import annotations

import argparse
import csv
import resource
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch
from _common import table
from bench_envs import machine_speed
from torch import Tensor

from kgnav.envs.rollout import stream_episodes
from kgnav.envs.vector import NavVectorEnv
from kgnav.systems.azhp.agent import AZHPAgent
from kgnav.systems.azhp.learner import TrainSpec, train_azhp
from kgnav.systems.azhp.model import AZHPConfig, AZHPModel

HOUSES = {"seed": 0, "episodes": 2000, "per_house": 10}


def _rates(
    label: str, batch: int, lockstep: int | None, procs: int, iterations: int, warmup_episodes: int, threads: int
) -> tuple[float, float, int, int]:
    """One training run: steps/s over its first ``iterations`` updates and in its steady state."""
    warm = -(-warmup_episodes // batch)
    config = AZHPConfig(variant="full", batch=batch)
    spec = TrainSpec(
        "house",
        HOUSES,
        iterations=max(2 * warm, iterations),
        threads=threads if procs == 1 else 1,
        lockstep=lockstep,
        processes=procs,
    )
    with tempfile.TemporaryDirectory() as tmp:
        train_azhp(config, spec, tmp, quiet=True)
        log = list(csv.DictReader((Path(tmp) / "log.csv").open()))
    first, warm_row, last = log[iterations - 1], log[warm - 1], log[2 * warm - 1]  # the steady state: warm updates
    steady_steps = int(last["env_steps"]) - int(warm_row["env_steps"])
    return (
        int(first["env_steps"]) / float(first["elapsed_s"]),
        steady_steps / (float(last["elapsed_s"]) - float(warm_row["elapsed_s"])),
        warm,
        steady_steps,
    )


def training(
    iterations: int,
    warmup_episodes: int,
    threads: int,
    processes: int = 1,
    repeats: int = 1,
    batches: tuple[int, ...] = (8, 64),
) -> tuple[list[list[object]], list[str]]:
    """Each loop's throughput over its first ``iterations`` updates and in its steady state.

    The first updates generate most of the houses they meet (12-14 ms a house, with its tables: the 2,000
    episodes lie in 200 houses, all kept once seen); a long run generates each house once. The steady
    state is read from ``log.csv`` over the updates after the first ``warmup_episodes`` episodes, for as
    many episodes again. With ``processes > 1`` the 64-episode loop runs again data-parallel
    (``--processes``: each process steps 64 / N episodes of every update with one torch thread, the
    gradients averaged), timed by the lead process's clock from its first update (start-up outside).
    ``repeats`` rounds run every loop once each, one after another, so that a change of the machine's
    speed falls on every loop alike; the table shows each loop's median rate and the ratios of the
    medians, and the second return lists every round's steady-state ratios. ``batches``: the episodes per
    update of the batched single-process loops (all in lock-step; the sequential loop plays 8).
    """
    with tempfile.TemporaryDirectory() as tmp:  # imports and first kernels, outside every timing
        train_azhp(
            AZHPConfig(variant="full", batch=2),
            TrainSpec("house", HOUSES, iterations=1, threads=threads),
            tmp,
            quiet=True,
        )
    loops: list[tuple[str, int, int | None, int]] = [("sequential batch-of-one", 8, 1, 1)]
    loops += [("batched", b, None, 1) for b in batches]
    if processes > 1:
        loops.append((f"batched, {processes} processes", 64, None, processes))
    runs: list[list[tuple[float, float, int, int]]] = [[] for _ in loops]
    rounds = []
    for _ in range(repeats):
        for k, loop in enumerate(loops):
            runs[k].append(_rates(*loop, iterations, warmup_episodes, threads))
        rounds.append(" / ".join(f"{r[-1][1] / runs[0][-1][1]:.1f}x" for r in runs[1:]))
    rows: list[list[object]] = []
    base = [statistics.median(r[0] for r in runs[0]), statistics.median(r[1] for r in runs[0])]
    for (label, batch, lockstep, procs), got in zip(loops, runs, strict=True):
        first_rate, steady_rate = statistics.median(r[0] for r in got), statistics.median(r[1] for r in got)
        rows.append(
            [
                label,
                batch,
                lockstep or -(-batch // procs),
                f"{first_rate:,.0f}",
                f"{first_rate / base[0]:.1f}x",
                got[0][2],
                got[0][3],
                f"{steady_rate:,.0f}",
                f"{steady_rate / base[1]:.1f}x",
            ]
        )
    return rows, rounds


def rollout(batch: int, rounds: int, threads: int) -> tuple[list[list[object]], list[float], dict[str, float]]:
    """Batched evaluation rollouts, then the same episodes again (every house kept).

    Returns the table rows, the per-call times of the forward in the second pass, and the work of the
    warm-up pass (untimed), counted by ``torch.utils.flop_counter``: ``flops_per_step`` of the matrix
    products per environment step (the attention kernels are not counted on CPU) and ``nodes``, the
    median real nodes of G_t that a full batch's navigator layer projects (for :func:`matmul_ceiling`).
    """
    from torch.utils.flop_counter import FlopCounterMode

    torch.manual_seed(0)
    model = AZHPModel(AZHPConfig(variant="full")).eval()
    venv = NavVectorEnv.make("house", batch, env_kwargs={**HOUSES, "max_steps": 15})
    agent = AZHPAgent(model, venv.envs[0].unwrapped.vocabulary)  # type: ignore[attr-defined]
    calls: list[float] = []
    sizes: list[int] = []

    def start(slot: int, obs: Any, info: dict[str, Any]) -> None:
        agent.reset(info["task"], obs, slot)

    def decide(slots: list[int], obs: list[Any], infos: list[dict[str, Any]]) -> tuple[list[int], Any]:
        t0 = time.perf_counter()
        out = agent.act(obs, infos, slots)
        calls.append(time.perf_counter() - t0)
        sizes.append(len(slots))
        return out

    nodes: list[int] = []  # the real nodes each decision's first navigator layer projects

    def count(module: Any, args: tuple[Tensor, ...]) -> None:
        nodes.append(args[0].shape[0])

    episodes = [(i, i) for i in range(rounds * batch)]
    rows = []
    counter = FlopCounterMode(display=False)
    hook = model.navigator.layers[0].linear1.register_forward_pre_hook(count)
    with torch.no_grad(), counter:  # warm-up: houses, tables, kernels; the work counted
        _, warm_steps = stream_episodes(venv, [(i, i) for i in range(batch)], start, decide)
    hook.remove()
    busy = [k for k, size in zip(nodes, sizes, strict=True) if size == batch]  # decisions with every slot busy
    work = {"flops_per_step": counter.get_total_flops() / warm_steps, "nodes": statistics.median(busy)}
    with torch.no_grad():
        for label in ("houses generated as met", "houses already generated"):  # the same episodes twice
            calls.clear()
            sizes.clear()
            t0 = time.perf_counter()
            _, steps = stream_episodes(venv, episodes, start, decide)
            elapsed = time.perf_counter() - t0
            rows.append([label, batch, len(episodes), steps, f"{elapsed:.2f}", f"{steps / elapsed:,.0f}"])
    full = [c for c, s in zip(calls, sizes, strict=True) if s == batch]  # calls with every slot busy
    return rows, full, work


def matmul_ceiling(nodes: float, dim: int = 128, repeats: int = 200) -> float:
    """The rate (FLOP/s, median, at torch's threads) of the navigator's widest projection: ``nodes`` rows, D_h → 3 D_h.

    The matrix products of a rollout step run near this rate at best, so the rollout's matrix-product work
    divided by it bounds the steps per second that any amount of Python and environment work leaves.
    """
    x, w, b = torch.randn(int(nodes), dim), torch.randn(3 * dim, dim), torch.randn(3 * dim)
    with torch.inference_mode():
        for _ in range(20):
            torch.nn.functional.linear(x, w, b)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            torch.nn.functional.linear(x, w, b)
            times.append(time.perf_counter() - t0)
    return 2 * int(nodes) * dim * 3 * dim / statistics.median(times)


def _shard(checkpoint: str, slots: int, episodes: list[tuple[int, int]], barrier: Any, queue: Any) -> None:
    """One process of :func:`rollout_processes`: its episodes through AZHP's slot-agent path, 1 torch thread."""
    from kgnav.eval.runner import stream_slot_agent
    from kgnav.systems.azhp.agent import AZHPPlanner

    planner = AZHPPlanner(checkpoint, threads=1)
    venv = NavVectorEnv.make("house", slots, env_kwargs={**HOUSES, "max_steps": 15})
    stream_slot_agent(planner, venv, episodes[:slots])  # warm-up: houses, tables, kernels
    for _ in range(2):  # houses generated as met, then kept
        barrier.wait()
        t0 = time.perf_counter()
        _, _, steps = stream_slot_agent(planner, venv, episodes)
        queue.put((steps, t0, time.perf_counter()))


def rollout_processes(batch: int, workers: int, rounds: int) -> list[list[object]]:
    """The rollout's episodes split over ``workers`` processes of ``batch / workers`` slots each.

    What ``kgnav run --planner azhp --lockstep B/W --workers W`` does with each process's share (the model
    is the one :func:`rollout` times, through the checkpoint file a user would pass); timed from a barrier
    after every process's warm-up to the last one's end, so process start-up and imports are outside.
    """
    import multiprocessing as mp

    from kgnav.systems.azhp.model import save_model

    torch.manual_seed(0)
    config = AZHPConfig(variant="full")
    episodes = [(i, i) for i in range(rounds * batch)]
    size = -(-len(episodes) // workers)
    ctx = mp.get_context("spawn")
    rows: list[list[object]] = []
    with tempfile.TemporaryDirectory() as tmp:
        checkpoint = str(save_model(Path(tmp) / "run", AZHPModel(config)))
        barrier, queue = ctx.Barrier(workers), ctx.Queue()
        procs = [
            ctx.Process(target=_shard, args=(checkpoint, batch // workers, episodes[k : k + size], barrier, queue))
            for k in range(0, len(episodes), size)
        ]
        for proc in procs:
            proc.start()
        for label in ("houses generated as met", "houses already generated"):
            parts = [queue.get() for _ in procs]
            steps = sum(p[0] for p in parts)
            elapsed = max(p[2] for p in parts) - min(p[1] for p in parts)
            rows.append(
                [
                    f"{label}, {workers} processes x {batch // workers}",
                    batch,
                    len(episodes),
                    steps,
                    f"{elapsed:.2f}",
                    f"{steps / elapsed:,.0f}",
                ]
            )
        for proc in procs:
            proc.join()
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--iterations", type=int, default=6, help="first updates timed per training variant")
    p.add_argument(
        "--warmup-episodes",
        type=int,
        default=384,
        help="episodes before the steady state is timed (as many again are timed)",
    )
    p.add_argument("--rounds", type=int, default=8, help="the rollout runs rounds x 64 episodes, slots kept busy")
    p.add_argument("--threads", type=int, default=1, help="torch threads (the machine has 2 cores)")
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="rounds of the training loops, every loop once a round (medians; a noisy machine: 3)",
    )
    p.add_argument(
        "--batches",
        type=int,
        nargs="+",
        default=[8, 64],
        help="episodes per update of the batched training loops (e.g. 8 64 128)",
    )
    p.add_argument(
        "--processes",
        type=int,
        default=2,
        help="also train the 64-episode loop and run the rollout split over this many processes, one "
        "torch thread each (1: not)",
    )
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    rows, rounds = training(
        args.iterations, args.warmup_episodes, args.threads, args.processes, args.repeats, tuple(args.batches)
    )
    torch.set_num_threads(args.threads)  # the data-parallel run's lead (this process) took one thread
    print(
        f"## AZHP training throughput (full, D_h 128, houses; env steps/s with backward; target: batched >= 10x "
        f"sequential)\n\nfirst {args.iterations} updates (houses generated as met), then the steady state: the "
        f"updates after {args.warmup_episodes} episodes, for as many episodes; medians of {args.repeats} "
        f"round(s)\n"
    )
    print(
        table(
            [
                "loop",
                "episodes/update",
                "lock-step",
                f"steps/s, first {args.iterations}",
                "x sequential",
                "steady updates",
                "env steps",
                "steps/s, steady",
                "x sequential",
            ],
            rows,
        )
    )
    print(
        f"\nsteady-state ratios to sequential, round by round ({', '.join(f'{r[0]} {r[1]}' for r in rows[1:])}): "
        + "; ".join(rounds)
    )
    rollout_rows, calls, work = rollout(64, args.rounds, args.threads)
    rate = matmul_ceiling(work["nodes"])
    if args.processes > 1:
        rollout_rows += rollout_processes(64, args.processes, args.rounds)
    print("\n## Batched rollout without backward (arg-max, torch.no_grad; target >= 3,000 steps/s)\n")
    print(table(["pass", "lock-step", "episodes", "env steps", "s", "steps/s"], rollout_rows))
    print(
        f"\nmatrix products: {work['flops_per_step'] / 1e6:.1f} MFLOP per env step (attention kernels not "
        f"counted); {torch.get_num_threads()} torch thread(s) run the navigator's projection ({work['nodes']:.0f} "
        f"real nodes x 128 -> 384) at "
        f"{rate / 1e9:.0f} GFLOP/s, so the matrix products alone bound one process at "
        f"{rate / work['flops_per_step']:,.0f} steps/s"
    )
    per_call = 1000 * statistics.median(calls)
    print("\n## One batched AZHP decision at B = 64 (target <= 1 ms per episode)\n")
    print(
        table(
            ["calls", "median ms per call", "ms per episode"], [[len(calls), f"{per_call:.1f}", f"{per_call / 64:.3f}"]]
        )
    )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\ntorch threads: {torch.get_num_threads()}; peak resident memory {peak:,.0f} MB; {machine_speed()}")


if __name__ == "__main__":
    main()
