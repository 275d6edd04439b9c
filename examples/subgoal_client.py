"""A robot's side of the sub-goal service: build the map, ask `kgnav serve` where to go, go there.

This is what a ROS node would do with its own maps (and what HSPNav's client does, Sec. III-C): each
step it fuses the camera frame into a top-down semantic map in the service's categories (floor, wall,
HSPNav's 7 goals, other object), posts the egocentric local map with the target and the pose, and moves
towards the answered pixel. The server runs here on a free loopback port in a thread; point ``--url`` at
a running ``kgnav serve [--checkpoint RUN]`` instead to use it (a trained network's maps use its 40
categories: ``GET /v1/version`` lists them).

Run: ``python examples/subgoal_client.py [--steps 60] [--url http://127.0.0.1:8000]`` (``pip install
'kgnav[serve]'``).
"""

from __future__ import annotations

import argparse
import contextlib
from typing import Any

import numpy as np

from kgnav.envs.objectnav import GOAL_CLASSES, make_objectnav
from kgnav.graph.semantic_map import SemanticMap

M, RESOLUTION = 128, 0.05  # the local map the robot posts: HSPNav's 128 x 128 cells of 5 cm around it


def drive(url: str, steps: int) -> dict[str, Any]:
    """One objectnav episode driven by the service's sub-goals; what happened."""
    from kgnav.serve import Client

    client = Client(url)
    categories = list(client.version()["categories"])
    env = make_objectnav(seed=0, episodes=4, actions="subgoal", local_map=M, max_steps=steps)
    obs, info = env.reset(seed=0, options={"episode": 2})
    target = info["task"].instruction.removeprefix("Find a ").rstrip(".")
    # the env's label ids -> the service's categories (a robot maps its segmenter's classes the same way)
    other = categories.index("other object")
    goal_of = {c: g for g, members in GOAL_CLASSES.items() for c in members}
    lookup = np.array(
        [
            categories.index(goal_of.get(n, n)) if goal_of.get(n, n) in categories else other
            for n in info["task"].vocabulary.labels
        ],
        np.int16,
    )
    x, y, _ = (float(v) for v in obs["pose"])
    world = SemanticMap((800, 800), (x - 20, y - 20), RESOLUTION, classes=len(categories), camera=env.camera)
    reasons: list[str] = []
    done = False
    while not done:
        top = obs["semantic_top3"]
        world.integrate(
            obs["depth"][..., 0],
            np.where(top >= 0, lookup[np.clip(top, 0, None)], -1),
            obs["semantic_conf"],
            tuple(float(v) for v in obs["pose"]),
        )
        local = world.crop(tuple(float(v) for v in obs["pose"]), M)  # K + 1 channels, row 0 ahead
        answer = client.subgoal(local, target=target, pose=obs["pose"], resolution=RESOLUTION)
        reasons.append(answer["reason"])
        row, col = answer["pixel"]
        obs, _, term, trunc, info = env.step(row * M + col)  # the env's sub-goal action is the same pixel
        done = term or trunc
    record = info["episode"]
    return {
        "target": target,
        "steps": record.steps,
        "success": bool(info["success"]),
        "reasons": {r: reasons.count(r) for r in sorted(set(reasons))},
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=60, help="step limit of the episode")
    p.add_argument("--url", help="a running `kgnav serve` (default: one started here)")
    args = p.parse_args(argv)
    from kgnav.serve.app import create_app
    from kgnav.serve.local import serving

    with contextlib.nullcontext(args.url) if args.url else serving(create_app()) as url:
        result = drive(url, args.steps)
    print(
        f"target {result['target']}: {'reached' if result['success'] else 'not reached'} in {result['steps']} "
        f"steps; the service's reasons: {result['reasons']}"
    )
    return result


if __name__ == "__main__":
    main()
