"""Load a scan, plan a shortest path, and score a trajectory with the official metrics.

Run: ``python examples/score_predictions.py`` (uses the small synthetic house in examples/data, or a
real scan when ``--connectivity`` points at the Matterport3D connectivity folder).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kgnav.datasets.vln import Episode
from kgnav.eval.scoring import Scorer, summarize
from kgnav.graph import MatterportScans

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--connectivity", default=str(HERE / "data" / "toyhouse.json"))
    parser.add_argument("--scan", default=None, help="scan id (the first one by default)")
    args = parser.parse_args(argv)

    scans = MatterportScans(args.connectivity)
    scan = args.scan or next(iter(scans))
    graph = scans[scan]
    start, *_, goal = graph.components()[0]  # two viewpoints of the largest component
    path = graph.shortest_path(start, goal)
    print(f"{graph}: shortest path {start} -> {goal}: {len(path)} viewpoints, {graph.distance(start, goal):.2f} m")

    episode = Episode("demo_0", scan, tuple(path), "go to the goal", 0.0, "r2r", (goal,))
    detour = [*path[:2], path[0], *path]  # step forward, come back, then follow the path
    scorer = Scorer(scans)
    for name, trajectory in (("shortest path", path), ("with a detour", detour), ("stop early", path[:1])):
        summary = summarize(scorer.score([episode], [trajectory]), "r2r")
        row = "  ".join(f"{k}={v:.3f}" for k, v in summary.items())
        print(f"{name:>14}: {row}")
    return summary


if __name__ == "__main__":
    main()
