"""Data-parallel learners: AZHP training throughput in 1 and 2 learners, local processes and Ray, with a cost model.

Side by side in one run, full AZHP on procedural houses (D_h ``--dim``, ``--batch`` episodes per update):
one process; two local processes (``kgnav train azhp --processes 2``); two learners with rank 1 on a local
Ray cluster (``--processes 2 --ray local``). Each trains ``--iterations`` fine-tuning updates from scratch
in a fresh folder; the rates are read from ``log.csv`` after the first ``--skip`` updates (setup and the
first houses excluded): environment steps per second and updates per second, the median over
``--repeats`` runs (the machine is shared: read the ratios, and their spread over runs).

Beside the measurement, the cost model of an update with M learners: each learner steps ``batch / M``
episodes in lock-step and backpropagates them, t(b) = a + c b with a (a step's fixed cost: one batched
forward whatever the batch) and c (per episode) fitted to one process at ``batch`` and ``batch / 2``
episodes; then the gradients are all-reduced (ring all-reduce: each learner sends and receives
2 (M − 1) / M times the gradient's bytes); rollout workers would add, per update, the weights' bytes
broadcast to each worker and the episodes' bytes returned. Printed for M = 1, 2, 8, 64 at a network
bandwidth of ``--gbps``, so a user can read off what a cluster would give, for the batch split over
the learners and for each learner stepping the whole ``batch`` (a larger batch an update); the overhead
of two learners
(the process group's calls, Ray's placement, two processes on this machine's cores) is the measured
two-learner time minus the model's, and is added for every M > 1.

Run: ``python benchmarks/bench_distributed.py [--iterations 12] [--skip 4] [--batch 16] [--dim 64]
[--repeats 2] [--gbps 10]``
"""

from __future__ import annotations

import argparse
import csv
import statistics
import tempfile
from pathlib import Path
from typing import Any

import torch
from _common import table

from kgnav.systems.azhp.learner import TrainSpec, train_azhp
from kgnav.systems.azhp.model import AZHPConfig, AZHPModel


def _rates(folder: Path, skip: int) -> tuple[float, float]:
    """Environment steps per second and updates per second after the first ``skip`` updates."""
    with open(folder / "log.csv") as f:
        rows = list(csv.DictReader(f))
    a, b = rows[skip - 1], rows[-1]
    seconds = float(b["elapsed_s"]) - float(a["elapsed_s"])
    steps = float(b["env_steps"]) - float(a["env_steps"])
    return steps / seconds, (len(rows) - skip) / seconds


def _train(args: argparse.Namespace, processes: int, ray: str | None, batch: int) -> tuple[float, float]:
    config = AZHPConfig(variant="full", dim=args.dim, batch=batch)
    spec = TrainSpec(
        "house",
        {"seed": 0, "episodes": 200},
        iterations=args.iterations,
        pretrain_iterations=0,
        threads=1,
        processes=processes,
    )
    with tempfile.TemporaryDirectory() as tmp:
        train_azhp(config, spec, Path(tmp) / "run", quiet=True, ray=ray)
        return _rates(Path(tmp) / "run", args.skip)


def main() -> None:
    """Print the measured table, then the cost model."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=12)
    parser.add_argument("--skip", type=int, default=4)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--dim", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--gbps", type=float, default=10.0, help="network bandwidth of the cost model (Gbit/s)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    half = max(1, args.batch // 2)
    setups: dict[str, tuple[int, str | None, int]] = {
        "1 learner": (1, None, args.batch),
        "2 local processes": (2, None, args.batch),
        "2 learners, rank 1 on Ray": (2, "local", args.batch),
        f"1 learner, {half} episodes (the model's fit)": (1, None, half),
    }
    measured: dict[str, list[tuple[float, float]]] = {k: [] for k in setups}
    for _ in range(args.repeats):
        for name, (processes, ray, batch) in setups.items():
            measured[name].append(_train(args, processes, ray, batch))
    try:
        import ray as ray_module

        ray_module.shutdown()
    except ImportError:
        pass
    one = statistics.median(u for _, u in measured["1 learner"])
    rows: list[list[Any]] = []
    for name, runs in measured.items():
        steps = [s for s, _ in runs]
        updates = [u for _, u in runs]
        median = statistics.median(updates)
        rows.append([name, statistics.median(steps), median, f"{min(updates):.3g}-{max(updates):.3g}", median / one])
    print(f"AZHP full, D_h {args.dim}, {args.batch} episodes an update, updates {args.skip + 1}-{args.iterations}")
    print(table(["learners", "env steps/s", "updates/s", "updates/s range", "vs 1 learner"], rows))

    model = AZHPModel(AZHPConfig(variant="full", dim=args.dim))
    grad_bytes = sum(p.numel() * p.element_size() for p in model.parameters() if p.requires_grad)
    weight_bytes = sum(p.numel() * p.element_size() for p in model.parameters())
    full_s = 1.0 / one  # seconds of one update on the whole batch in one learner
    half_s = 1.0 / statistics.median(u for _, u in measured[f"1 learner, {half} episodes (the model's fit)"])
    per_episode = max(0.0, (full_s - half_s) / (args.batch - half)) if args.batch > half else 0.0
    fixed_step = max(0.0, full_s - per_episode * args.batch)

    def compute(m: int) -> float:
        return fixed_step + per_episode * args.batch / m

    bandwidth = args.gbps * 1e9 / 8
    measured_two = 1.0 / statistics.median(u for _, u in measured["2 learners, rank 1 on Ray"])
    overhead = max(0.0, measured_two - (compute(2) + grad_bytes / bandwidth))
    model_rows = []
    for m in (1, 2, 8, 64):
        allreduce = 2 * (m - 1) / m * grad_bytes / bandwidth
        seconds = compute(m) + allreduce + (overhead if m > 1 else 0.0)
        model_rows.append([m, compute(m) * 1e3, allreduce * 1e3, seconds * 1e3, 1.0 / seconds, full_s / seconds])
    print(
        f"\ncost model: t(b) = {fixed_step * 1e3:.0f} ms + {per_episode * 1e3:.1f} ms x b episodes an update; "
        f"gradients {grad_bytes / 2**20:.2f} MiB (weights {weight_bytes / 2**20:.2f} MiB, what a rollout worker "
        f"would receive each update) at {args.gbps:g} Gbit/s; {overhead * 1e3:.0f} ms an update of two learners' "
        "overhead (measured on Ray minus the model)"
    )
    print(f"the batch of {args.batch} episodes split over M learners (the same updates, sooner):")
    print(
        table(
            ["learners M", "compute ms", "all-reduce ms", "update ms", "updates/s", "speed-up"],
            model_rows,
        )
    )
    weak = []
    for m in (1, 2, 8, 64):
        seconds = full_s + 2 * (m - 1) / m * grad_bytes / bandwidth + (overhead if m > 1 else 0.0)
        weak.append([m, m * args.batch, seconds * 1e3, m * args.batch / seconds, m * full_s / seconds])
    print(f"each of M learners stepping {args.batch} episodes (an M times larger batch an update, as the papers'):")
    print(table(["learners M", "episodes an update", "update ms", "episodes/s", "speed-up"], weak))


if __name__ == "__main__":
    main()
