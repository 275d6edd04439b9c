"""HSPNav's evaluation speed: one episode at a time against episodes in lock-step (issue: HSPNav, defect 7).

Runs the same test episodes (objectnav seed 1000, the table's houses) with ``kgnav run``'s runner, one
process, one torch thread: ``--lockstep 1`` (a forward pass per step of each episode) beside ``--lockstep
B`` (one forward pass a step for B episodes), prints seconds per episode and per step, the projection to
the table's 687 episodes on two processes, and that the trajectories agree. A profile of one step's parts
(the env's render, the perception, the network) follows with ``--profile``.

Run: ``python benchmarks/bench_hspnav_eval.py --checkpoint RUN [--episodes 8] [--lockstep 1 8 16]``
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import torch
from _common import table

from kgnav.eval.runner import RunSpec, run
from kgnav.systems.hspnav.agent import load_hspnav

TEST_EPISODES = 687


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--checkpoint", required=True, help="a `kgnav train hspnav` run")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--lockstep", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--profile", action="store_true", help="profile the first setting's run")
    args = parser.parse_args()
    torch.set_num_threads(1)
    _, config, _, _ = load_hspnav(args.checkpoint, "cpu", True)
    env = {"seed": 1000, "episodes": TEST_EPISODES, "actions": "subgoal", "local_map": config.map_size}
    rows, first = [], None
    for b in args.lockstep:
        spec = RunSpec("objectnav", "hspnav", env, {"checkpoint": args.checkpoint}, seed=1000, lockstep=b)
        profiler = cProfile.Profile() if args.profile and not rows else None
        start = time.perf_counter()
        if profiler is not None:
            profiler.enable()
        result = run(spec, episodes=list(range(args.episodes)))
        if profiler is not None:
            profiler.disable()
        wall = time.perf_counter() - start
        steps = float(result.records["steps"].sum())
        same = "-" if first is None else ("yes" if result.predictions == first else "NO")
        first = first if first is not None else result.predictions
        per = wall / args.episodes
        rows.append([b, per, 1e3 * wall / steps, TEST_EPISODES * per / 2 / 60, same])
        if profiler is not None:
            pstats.Stats(profiler).sort_stats("cumulative").print_stats(25)
    print(f"{args.episodes} objectnav test episodes, M = {config.map_size}, gsp {config.gsp}; one process, 1 thread")
    print(table(["lockstep", "s / episode", "ms / step", "687 episodes, 2 processes (min)", "same paths"], rows))


if __name__ == "__main__":
    main()
