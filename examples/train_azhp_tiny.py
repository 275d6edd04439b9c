"""Train a small AZHP on procedural houses for a few minutes, compare it with random search, draw its zones.

Run: ``python examples/train_azhp_tiny.py [--minutes 3] [--out runs/azhp-tiny]`` (the test suite runs it
with ``--iterations 3``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from kgnav.envs import make
from kgnav.envs.render import plot_zones, save_png
from kgnav.eval.runner import RunSpec, run
from kgnav.planners import make_planner
from kgnav.systems.azhp.learner import TrainSpec, train_azhp
from kgnav.systems.azhp.model import AZHPConfig


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--iterations", type=int, help="stop after this many updates instead")
    parser.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "kgnav-azhp-tiny"))
    args = parser.parse_args(argv)

    config = AZHPConfig(variant="full", dim=64, width=32, layers=1, batch=4, lr=1e-3)
    houses = {"seed": 0, "episodes": 400, "per_house": 20}
    summary = train_azhp(config, TrainSpec("house", houses, minutes=args.minutes, iterations=args.iterations), args.out)
    print(f"trained {summary['iterations']} updates ({summary['episodes']} episodes) in {summary['elapsed_s']:.0f} s")

    test = {"seed": 99, "episodes": 30, "per_house": 10, "max_steps": config.max_steps}
    scores = {
        name: run(RunSpec("house", name, test, kwargs, seed=0)).summary["sr"]
        for name, kwargs in (("azhp", {"checkpoint": args.out}), ("random", {}))
    }
    print(f"SR on 30 unseen-house episodes: AZHP {100 * scores['azhp']:.0f}%, random {100 * scores['random']:.0f}%")

    env = make("house", **test)
    planner = make_planner("azhp", checkpoint=args.out)
    obs, info = env.reset(seed=0, options={"episode": 0})
    planner.reset(info["task"], obs, info, seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(planner.act(obs, info))
        done = terminated or truncated
    agent, state = planner.agent, env.state  # type: ignore[attr-defined]
    memory = agent.episode()
    fig = plot_zones(
        state.scene,
        state.trajectory,
        memory.zones_history,
        memory.partition_steps,
        title=state.task.episode.instruction,
    )
    print("zones:", save_png(fig, Path(args.out) / "zones.png"))
    return scores


if __name__ == "__main__":
    main()
