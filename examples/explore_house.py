"""Generate a procedural house from the shipped knowledge, search it with two planners, draw one episode.

Run: ``python examples/explore_house.py [--episodes 30] [--seed 0] [--out house.png]``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from kgnav.envs import make
from kgnav.envs.render import plot_scene, save_png
from kgnav.eval.runner import RunSpec, run
from kgnav.planners import make_planner


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "kgnav-house.png"))
    args = parser.parse_args(argv)

    env = make("house", seed=args.seed, episodes=args.episodes)
    scene, task = env.tasks.get(0)
    g = scene.graph
    print(
        f"{scene.scan}: {len(scene.rooms)} rooms, {g.num_nodes} viewpoints, {g.num_edges} edges, "
        f"{len(scene.objects)} objects"
    )
    print("rooms:", ", ".join(r.kind for r in scene.rooms))
    print("episode 0:", task.episode.instruction)

    results = {}
    for name in ("knowledge", "frontier", "random"):
        spec = RunSpec("house", name, {"seed": args.seed, "episodes": args.episodes}, seed=args.seed)
        results[name] = run(spec).summary
        print(
            f"{name:>9}: SR {100 * results[name]['sr']:5.1f}  SPL {100 * results[name]['spl']:5.1f}  "
            f"RGS {100 * results[name]['rgs']:5.1f}"
        )

    planner = make_planner("knowledge")
    obs, info = env.reset(seed=args.seed, options={"episode": 0})
    planner.reset(info["task"], obs, info, seed=args.seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(planner.act(obs, info))
        done = terminated or truncated
    state = env.state
    assert state is not None
    fig = plot_scene(
        scene, state.trajectory, state.goals.tolist(), highlight=task.episode.obj_id, title=task.episode.instruction
    )
    print("picture:", save_png(fig, args.out))
    return results


if __name__ == "__main__":
    main()
