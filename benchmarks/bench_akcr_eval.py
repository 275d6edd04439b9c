"""AKCR-AH's evaluation speed: one episode at a time against episodes in lock-step (issue: AKCR-AH, point 5).

Runs the same ASKNAV episodes with ``kgnav run``'s runner, one process, one torch thread: ``--lockstep 1``
(a forward pass per step of each episode) beside ``--lockstep B`` (one forward pass a step for the B
running episodes, each slot restarting when its episode ends), prints seconds per episode and per step,
the projection to 1,000 episodes, and that the trajectories agree.

Run: ``python benchmarks/bench_akcr_eval.py --checkpoint RUN [--episodes 64] [--lockstep 1 16 64]
[--split val_unseen] [--assistant]``
"""

from __future__ import annotations

import argparse
import time

import torch
from _common import table

from kgnav.eval.runner import RunSpec, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--checkpoint", required=True, help="a `kgnav train akcr` run")
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--lockstep", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument("--split", default="val_unseen")
    parser.add_argument("--assistant", action="store_true", help="with the assistant (its ask rules)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = {"split": args.split, "actions": "local"}
    wrappers = ("assistant",) if args.assistant else ()
    rows, first = [], None
    for b in args.lockstep:
        spec = RunSpec("asknav", "akcr", env, {"checkpoint": args.checkpoint}, wrappers=wrappers, lockstep=b)
        start = time.perf_counter()
        result = run(spec, episodes=list(range(args.episodes)))
        wall = time.perf_counter() - start
        steps = float(result.records["steps"].sum())
        same = "-" if first is None else ("yes" if result.predictions == first else "NO")
        first = first if first is not None else result.predictions
        per = wall / args.episodes
        rows.append([b, per, 1e3 * wall / steps, 1000 * per / 60, same])
    help_ = "with the assistant" if args.assistant else "no assistant"
    print(f"{args.episodes} asknav {args.split} episodes, {help_}; one process, 1 thread")
    print(table(["lockstep", "s / episode", "ms / step", "1,000 episodes (min)", "same paths"], rows))


if __name__ == "__main__":
    main()
