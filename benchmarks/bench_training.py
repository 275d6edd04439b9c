"""The batched learning engine: AZHP training throughput, batched rollouts, the batched forward.

Side by side in one run, on procedural houses, full AZHP at D_h = 128 (the CPU default):

1. Training throughput, environment steps per second with forward and backward passes included: the
   sequential batch-of-one loop (8 episodes per update played one after another, one forward per decision
   of one episode: ``TrainSpec(lockstep=1)``, what ``kgnav train azhp`` did before the engine) against the
   batched loop (8 and 64 episodes per update in lock-step, one forward per step for the batch).
   Target: batched ≥ 10× sequential (84-90 steps/s before the engine).
2. Batched rollout without backward (evaluation: ``torch.no_grad``, arg-max), 64 episodes in lock-step,
   a slot whose episode ends starting the next (:func:`kgnav.train.loop.stream_episodes`), after a warm-up
   pass. Target: ≥ 3,000 steps/s.
3. The batched forward of one learned AZHP decision (features, navigator, SSM, SZP + GZS where zones
   switch, grounding) at B = 64: median ms per call and per episode. Target: ≤ 1 ms per episode.

The threads torch used and the peak resident memory of the process are printed with the tables.

Run: ``python benchmarks/bench_training.py [--iterations 6] [--threads 1]``
"""

from __future__ import annotations

import argparse
import resource
import statistics
import tempfile
import time
from typing import Any

import torch
from _common import table
from bench_envs import machine_speed

from kgnav.envs.vector import NavVectorEnv
from kgnav.nn.azhp import AZHPConfig, AZHPModel
from kgnav.planners.azhp import AZHPAgent
from kgnav.train.azhp import TrainSpec, train
from kgnav.train.loop import stream_episodes

HOUSES = {"seed": 0, "episodes": 2000, "per_house": 10}


def training(iterations: int, threads: int) -> list[list[object]]:
    rows = []
    base = None
    for label, batch, lockstep in (("sequential batch-of-one", 8, 1), ("batched", 8, None), ("batched", 64, None)):
        config = AZHPConfig(variant="full", batch=batch)
        spec = TrainSpec("house", HOUSES, iterations=iterations, threads=threads, lockstep=lockstep)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            summary = train(config, spec, tmp, quiet=True)
            elapsed = time.perf_counter() - t0
        rate = summary["env_steps"] / elapsed
        base = base or rate
        rows.append([label, batch, lockstep or batch, summary["episodes"], summary["env_steps"], f"{elapsed:.1f}",
                     f"{rate:,.0f}", f"{rate / base:.1f}x"])  # fmt: skip
    return rows


def rollout(batch: int, rounds: int, threads: int) -> tuple[list[object], list[float]]:
    """Batched evaluation rollouts; returns the table row and the per-call times of the forward."""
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

    with torch.no_grad():
        stream_episodes(venv, [(i, i) for i in range(batch)], start, decide)  # warm-up: houses, tables, kernels
        calls.clear()
        sizes.clear()
        t0 = time.perf_counter()
        _, steps = stream_episodes(venv, [(i, i) for i in range(rounds * batch)], start, decide)
    elapsed = time.perf_counter() - t0
    full = [c for c, s in zip(calls, sizes, strict=True) if s == batch]  # calls with every slot busy
    row = [batch, rounds * batch, steps, f"{elapsed:.2f}", f"{steps / elapsed:,.0f}"]
    return row, full


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--iterations", type=int, default=6, help="updates per training variant")
    p.add_argument("--rounds", type=int, default=8, help="the rollout runs rounds x 64 episodes, slots kept busy")
    p.add_argument("--threads", type=int, default=1, help="torch threads (the machine has 2 cores)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    rows = training(args.iterations, args.threads)
    print(f"## AZHP training throughput (full, D_h 128, houses; {args.iterations} updates each; "
          f"target: batched >= 10x sequential)\n")  # fmt: skip
    print(table(["loop", "episodes/update", "lock-step", "episodes", "env steps", "s", "steps/s", "x sequential"],
                rows))  # fmt: skip
    row, calls = rollout(64, args.rounds, args.threads)
    print("\n## Batched rollout without backward (arg-max, torch.no_grad; target >= 3,000 steps/s)\n")
    print(table(["lock-step", "episodes", "env steps", "s", "steps/s"], [row]))
    per_call = 1000 * statistics.median(calls)
    print("\n## One batched AZHP decision at B = 64 (target <= 1 ms per episode)\n")
    print(table(["calls", "median ms per call", "ms per episode"], [[len(calls), f"{per_call:.1f}",
                                                                     f"{per_call / 64:.3f}"]]))  # fmt: skip
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\ntorch threads: {torch.get_num_threads()}; peak resident memory {peak:,.0f} MB; {machine_speed()}")


if __name__ == "__main__":
    main()
