"""AKCR-AH's Fig. 5 analogue on procedural ASKNAV houses, from scratch, on CPU.

Five variants — AK (full), NQ (never asks), NK (no knowledge graph, no room reasoning), NQK (neither),
VNLA-Direct (an LSTM encoder-decoder with direct intervention) — each trained with the same budget
(updates × episodes per update) per seed on the training split, then evaluated greedily on val_seen and
val_unseen (never used for tuning) with the assistant where the variant asks. The frontier and knowledge
planners run on the same episodes (global layout, with and without the assistant). Finished runs are
reused, so the command resumes.

Run: ``python experiments/akcr/tables.py --out runs/akcr [--seeds 2] [--iterations 400] [--jobs 2]``;
``--timing 25`` instead times each variant alone (25 updates, 2 threads) and extrapolates to the budget.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from kgnav.systems.akcr.learner import AKCRRun
from kgnav.systems.akcr.model import AKCR_VARIANTS, AKCRConfig

ITERATIONS = 400
"""Updates per run (the same for every variant)."""
BATCH = 32
"""Episodes per update (the paper's 100 is 3x slower per update on 2 cores)."""
EVAL_EPISODES = 1000
"""Episodes per evaluation split (all of val_seen and val_unseen)."""


def protocol_run(variant: str) -> AKCRRun:
    """The training run of a variant (paper sizes: D_w 300, D_h 512; batch 32)."""
    return AKCRRun(model=replace(AKCRConfig(variant=variant)), env={"split": "train", "episodes": None}, batch=BATCH)


def train_one(variant: str, seed: int, out: Path, iterations: int) -> None:
    """Train one run (in this process) unless it is complete."""
    from kgnav.systems.akcr.learner import train_akcr

    folder = out / f"{variant}-s{seed}"
    if (folder / "COMPLETE").is_file():
        return
    t0 = time.perf_counter()
    train_akcr(protocol_run(variant), folder, iterations=iterations, seed=seed, threads=1, quiet=True)
    print(f"trained {folder.name} in {time.perf_counter() - t0:.0f} s", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/akcr")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--iterations", type=int, default=ITERATIONS)
    p.add_argument("--jobs", type=int, default=2, help="training processes at once")
    p.add_argument("--variants", nargs="*", default=list(AKCR_VARIANTS))
    p.add_argument("--train-one", nargs=2, metavar=("VARIANT", "SEED"), help=argparse.SUPPRESS)
    p.add_argument("--stage", choices=("all", "train", "eval"), default="all")
    p.add_argument("--timing", type=int, metavar="UPDATES", help="time each variant alone for UPDATES updates")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.timing:
        import tempfile

        from kgnav.systems.akcr.learner import train_akcr

        for v in args.variants:
            with tempfile.TemporaryDirectory() as tmp:
                s = train_akcr(protocol_run(v), Path(tmp) / v, iterations=args.timing, seed=5, threads=2, quiet=True)
            per = s["elapsed_s"] / args.timing
            print(f"{v}: {per:.2f} s per update -> {per * args.iterations / 60:.1f} min for {args.iterations} updates")
        return 0
    if args.train_one:
        train_one(args.train_one[0], int(args.train_one[1]), out, args.iterations)
        return 0
    if args.stage in ("all", "train"):
        queue = [(v, s) for s in range(args.seeds) for v in args.variants]
        running: list[subprocess.Popen[bytes]] = []
        while queue or running:
            running = [r for r in running if r.poll() is None]
            while queue and len(running) < args.jobs:
                v, s = queue.pop(0)
                log = (out / f"{v}-s{s}.log").open("w")
                cmd = [
                    sys.executable,
                    __file__,
                    "--out",
                    str(out),
                    "--iterations",
                    str(args.iterations),
                    "--train-one",
                    v,
                    str(s),
                ]
                running.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT))
            time.sleep(5)
    if args.stage in ("all", "eval"):
        from kgnav.systems.akcr.evaluate import results_table

        rows = results_table(out, args.variants, args.seeds, EVAL_EPISODES)
        (out / "table.json").write_text(json.dumps(rows, indent=1))
        print(format_table(rows))
    return 0


def format_table(rows: dict[str, Any]) -> str:
    """The README table: per variant and split, mean ± spread over seeds."""
    head = (
        "| agent | split | SR % | RSR % | NE m | asks / ep | asks per rule (arrive / deviate / uncertain / unmoved) |"
    )
    lines = [head, "|---|---|---|---|---|---|---|"]
    for name, per_split in rows.items():
        for split, r in per_split.items():

            def cell(key: str, scale: float = 100.0, digits: int = 1, r: dict[str, Any] = r) -> str:
                vals = [scale * x for x in r[key]]
                if len(vals) > 1:
                    return f"{statistics.mean(vals):.{digits}f} ± {statistics.stdev(vals):.{digits}f}"
                return f"{vals[0]:.{digits}f}"

            rules = " / ".join(
                f"{statistics.mean(r[f'ask_{k}']):.2f}" for k in ("arrive", "deviate", "uncertain", "unmoved")
            )
            lines.append(
                f"| {name} | {split} | {cell('sr')} | {cell('rsr')} | {cell('ne', 1.0, 2)} | "
                f"{cell('asks', 1.0, 2)} | {rules} |"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
