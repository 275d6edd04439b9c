"""Where a policy without help agrees with the shortest-path teacher, and how its episodes end.

For AKCR-AH runs (greedy, local layout, no assistant) and the frontier and knowledge planners (global
layout on the same 25-hop walking budget) on the same ``val_seen`` episodes: the share of decisions whose
move is the teacher's next hop (at the first step, where every agent sees the same state, and over every
decision that moves to a neighbour or stops), the share of hops into a node already visited, and how the
episodes end (a stop at the goal, a stop elsewhere, out of steps). Imitating the teacher is what
training optimises; this shows how far that objective separates a learned policy from the explorers.

Run: ``KGNAV_DATA=../shared/data python experiments/akcr/agreement.py RUN [RUN ...] [--episodes 300]``
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from kgnav.envs import make_asknav
from kgnav.envs.wrappers import wrap
from kgnav.planners import make_planner
from kgnav.systems.akcr.policy import AKCRPolicy, load_akcr

Act = Callable[[dict[str, Any], dict[str, Any]], int]


def _episodes(env: Any, episodes: int, begin: Callable[[int, dict[str, Any], dict[str, Any]], Act]) -> dict[str, float]:
    """Run ``episodes`` episodes of one agent; ``begin`` resets it and returns its act function."""
    base = env.unwrapped
    first, every, revisits, hops = [], [], 0, 0
    ends = {"stop at goal": 0, "stop elsewhere": 0, "out of steps": 0}
    for i in range(episodes):
        obs, info = env.reset(seed=i, options={"episode": i})
        act = begin(i, obs, info)
        for t in range(base.max_steps):
            teacher = int(info["teacher"].shortest)
            a = act(obs, info)
            nbrs = obs["neighbours"]
            if base.local or a in set(nbrs[nbrs >= 0].tolist()) or a == base.stop_action:
                (first if t == 0 else every).append(a == teacher)
            before = len(base.state.trajectory)
            visited = set(base.state.trajectory)
            obs, _, terminated, truncated, info = env.step(a)
            walked = base.state.trajectory[before:]
            hops += len(walked)
            revisits += sum(v in visited for v in walked)
            if terminated or truncated:
                key = "out of steps" if not terminated else "stop at goal" if info["success"] else "stop elsewhere"
                ends[key] += 1
                break
    every += first
    return {
        "agree@0": float(np.mean(first)),
        "agree": float(np.mean(every)),
        "revisits": revisits / max(1, hops),
        **{k: v / episodes for k, v in ends.items()},
    }


def planner_row(name: str, episodes: int) -> dict[str, float]:
    """A registered planner in the global layout on the 25-hop budget."""
    env = wrap(make_asknav(seed=0, episodes=episodes, split="val_seen", max_hops=25), ["teacher"])
    planner = make_planner(name)

    def begin(i: int, obs: dict[str, Any], info: dict[str, Any]) -> Act:
        planner.reset(info["task"], obs, info, seed=i)
        return planner.act

    return _episodes(env, episodes, begin)


def run_row(run: Path, episodes: int) -> dict[str, float]:
    """An AKCR-AH run, greedy, in the local layout, without the assistant (one episode at a time)."""
    model, _ = load_akcr(run)
    model.eval()
    env = wrap(make_asknav(seed=0, episodes=episodes, split="val_seen", actions="local"), ["teacher"])
    policy = AKCRPolicy(model)
    external = model.external_features()

    def begin(i: int, obs: dict[str, Any], info: dict[str, Any]) -> Act:
        policy.begin([str(info["task"].instruction)], external)

        def act(obs: dict[str, Any], info: dict[str, Any]) -> int:
            return int(policy.step([0], [obs])["logits"].argmax(-1)[0])

        return act

    with torch.no_grad():
        return _episodes(env, episodes, begin)


def main() -> None:
    """Print one row per agent."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", type=Path, help="kgnav train akcr run folders")
    parser.add_argument("--episodes", type=int, default=300, help="val_seen episodes (default 300)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = {f"{p} (25 hops)": planner_row(p, args.episodes) for p in ("frontier", "knowledge")}
    rows |= {str(run): run_row(run, args.episodes) for run in args.runs}
    cols = list(next(iter(rows.values())))
    width = max(len(k) for k in rows)
    print(f"{'agent':<{width}}  " + "  ".join(f"{c:>14}" for c in cols))
    for name, row in rows.items():
        print(f"{name:<{width}}  " + "  ".join(f"{row[c]:>14.3f}" for c in cols))


if __name__ == "__main__":
    main()
