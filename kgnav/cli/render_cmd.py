"""``kgnav render`` (a scene from above, a planner's trajectory on it) and ``kgnav demo`` (knowledge vs random)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from kgnav.cli.args import count
from kgnav.cli.limits import MAX_EPISODES
from kgnav.cli.run_cmd import _env_kwargs, _env_options, _model_options, _planners, format_rows, resolve_planner

__all__ = ["add_parser", "demo_command", "render_command"]


def add_parser(sub: Any) -> None:
    """Register ``render`` and ``demo``."""
    from kgnav.registry import names

    r = sub.add_parser("render", help="draw a scene from above with a planner's trajectory (PNG)")
    _env_options(r)
    r.add_argument(
        "--planner",
        choices=_planners(names),
        help="planner whose trajectory to draw (default oracle; with --checkpoint RUN: the run's system)",
    )
    r.add_argument("--episode", type=count(0), default=0, help="episode index (default 0)")
    _model_options(p=r, checkpoint_help="a run folder of `kgnav train <system>` (azhp: also draws its zones)")
    r.add_argument("--out", required=True, help="PNG to write")
    r.set_defaults(handler=render_command)

    d = sub.add_parser(
        "demo",
        help="knowledge-guided vs random search in procedural houses (no data needed)",
        description="Build procedural houses from the shipped knowledge, run the knowledge-guided "
        "and random planners on find-the-object episodes, print metrics, write a PNG.",
    )
    d.add_argument("--episodes", type=count(1, MAX_EPISODES), default=100, help="episodes (default 100)")
    d.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    d.add_argument("--out", default="kgnav-demo.png", help="trajectory picture to write (default kgnav-demo.png)")
    d.set_defaults(handler=demo_command)


def _rollout(env: Any, planner: Any, episode: int, seed: int) -> dict[str, Any]:
    from kgnav.eval.runner import rollout

    return rollout(env, planner, episode, seed)


def _draw(env: Any, info: dict[str, Any], out: str | Path, label: str) -> Path:
    from kgnav.envs.render import plot_scene, save_png
    from kgnav.metrics import episode_metrics

    s = env.unwrapped.state
    m = episode_metrics(info["episode"])
    title = f"{label}: {s.task.episode.instruction}\nSR {m['sr']:.0f}  SPL {m['spl']:.2f}  TL {m['tl']:.1f} m"
    fig = plot_scene(s.scene, s.trajectory, s.goals.tolist(), highlight=s.task.episode.obj_id, title=title)
    return save_png(fig, out)


def render_command(args: argparse.Namespace) -> int:
    """Run one episode and draw it."""
    from kgnav.eval.runner import RunSpec, environment
    from kgnav.planners import make_planner

    planner_kwargs = resolve_planner(args, default="oracle")
    if args.env == "grid":
        return _render_grid(args)
    if args.env == "objectnav":
        return _render_objectnav(args, planner_kwargs)
    spec = RunSpec(
        args.env,
        args.planner,
        _env_kwargs(args, args.episode + 1),
        planner_kwargs,
        seed=args.seed,
        wrappers=tuple(args.wrapper),
    )
    env = environment(spec)
    planner = make_planner(args.planner, **planner_kwargs)
    info = _rollout(env, planner, args.episode, args.seed)
    print(f"wrote {_draw(env, info, args.out, args.planner)}")
    agent = getattr(planner, "agent", None)
    memory = agent.episode() if agent is not None else None
    if memory is not None and memory.zones_history:
        from kgnav.envs.render import plot_zones, save_png

        s = env.unwrapped.state  # type: ignore[attr-defined]
        fig = plot_zones(
            s.scene, s.trajectory, memory.zones_history, memory.partition_steps, title=s.task.episode.instruction
        )
        zones_png = Path(args.out).with_name(Path(args.out).stem + "_zones.png")
        print(f"wrote {save_png(fig, zones_png)} (zone partitions over time)")
    return 0


def _render_objectnav(args: argparse.Namespace, planner_kwargs: dict[str, Any]) -> int:
    """One objectnav episode with the top-down semantic map built from its frames (HSPNav Sec. III-A)."""
    from kgnav.envs.render import plot_semantic_map, save_png
    from kgnav.eval.runner import RunSpec, environment
    from kgnav.graph.semantic_map import SemanticMap
    from kgnav.planners import make_planner

    spec = RunSpec(
        "objectnav",
        args.planner,
        _env_kwargs(args, args.episode + 1),
        planner_kwargs,
        seed=args.seed,
        wrappers=tuple(args.wrapper),
    )
    env = environment(spec)
    base = env.unwrapped
    planner = make_planner(args.planner, **planner_kwargs)
    obs, info = env.reset(seed=args.seed + args.episode, options={"episode": args.episode})
    planner.reset(info["task"], obs, info, seed=args.seed + args.episode)
    hr = base.raster
    m = SemanticMap(
        hr.raster.height.shape,
        hr.raster.origin,
        hr.raster.resolution,
        classes=len(base.vocabulary.labels),
        camera=base.camera,
    )
    poses: list[tuple[float, float, float]] = [(float(obs["pose"][0]), float(obs["pose"][1]), float(obs["pose"][2]))]
    done = False
    while not done:
        m.integrate(obs["depth"][..., 0], obs["semantic_top3"], obs["semantic_conf"], poses[-1])
        obs, _, terminated, truncated, info = env.step(planner.act(obs, info))
        poses.append((float(obs["pose"][0]), float(obs["pose"][1]), float(obs["pose"][2])))
        done = terminated or truncated
    record = info["episode"]
    title = (
        f"{info['task'].instruction if 'task' in info else record.target}: {args.planner}, "
        f"{'success' if info['success'] else 'failure'} in {record.steps} steps"
    )
    fig = plot_semantic_map(
        m.labels[..., 0],
        m.observed,
        hr.raster.origin,
        hr.raster.resolution,
        poses,
        goal=base.episode.target,
        names=base.vocabulary.labels,
        title=title,
    )
    print(f"wrote {save_png(fig, args.out)}")
    return 0


def _render_grid(args: argparse.Namespace) -> int:
    """SF-ODNav's Fig. 1: successor-feature similarity to one goal, and the longest successful greedy path."""
    import numpy as np
    import torch

    from kgnav.envs.render import plot_grid_values, save_png
    from kgnav.errors import ConfigError
    from kgnav.eval.runner import RunSpec, environment
    from kgnav.graph.grid import STAY
    from kgnav.systems.sfodnav.model import check_matches, load_sfodnav
    from kgnav.systems.sfodnav.pairs import SUCCESS, greedy_actions, roll_all

    if args.planner != "sfodnav" or not args.checkpoint:
        fix = "on grid worlds kgnav render draws an SF-ODNav run: --planner sfodnav --checkpoint RUN"
        raise ConfigError("--planner", args.planner, fix=fix)
    env = environment(RunSpec("grid", "sfodnav", _env_kwargs(args, args.episode + 1), seed=args.seed)).unwrapped
    model = load_sfodnav(args.checkpoint, device=args.device, allow_partial=args.allow_partial)
    world = env.world  # type: ignore[attr-defined]
    images = env.images.all(0)  # type: ignore[attr-defined]
    check_matches(model, world.name, images.shape[1:3], args.checkpoint)
    goal = int(env.episodes[args.episode][1])  # type: ignore[attr-defined]
    psi = model.psi(images).float()
    similarity = (psi[:, STAY] @ psi[goal, STAY]).numpy().reshape(-1, 4).mean(1)  # per cell, over headings
    valid = torch.from_numpy(world.valid)  # masked as the planner masks them
    actions = greedy_actions(psi, goals=np.array([goal]), valid=valid)
    result = roll_all(world, actions, goals=np.array([goal]), max_steps=env.max_steps)  # type: ignore[attr-defined]
    won = np.flatnonzero(result.outcome[0] == SUCCESS)
    path: list[tuple[int, int]] = []
    if won.size:
        state = int(won[np.argmax(result.moves[0, won])])
        path.append(world.cell_of(state))
        for _ in range(int(result.moves[0].max())):
            a = int(actions[0, state])
            if a == STAY:
                break
            state = int(world.transitions[state, a])
            path.append(world.cell_of(state))
    osr = float((result.outcome[0] == SUCCESS).mean())
    title = (
        f"{world.name}: goal state {goal}; {100 * osr:.1f} % of starts succeed; "
        f"longest successful path {len(path) - 1 if path else 0} actions"
    )
    fig = plot_grid_values(world.cells, similarity, path, world.cell_of(goal), title=title)
    print(f"wrote {save_png(fig, args.out)}")
    return 0


def demo_command(args: argparse.Namespace) -> int:
    """Knowledge-guided vs random on procedural houses; prints a table and writes one picture."""
    from kgnav.eval.runner import RunSpec, environment, run
    from kgnav.planners import make_planner

    env_kwargs = {"seed": args.seed, "episodes": args.episodes}
    rows = {}
    start = time.perf_counter()
    for name in ("knowledge", "frontier", "random"):
        result = run(RunSpec("house", name, env_kwargs, seed=args.seed), quiet=False)
        rows[name] = result.summary
        if name == "knowledge":
            records = result.records
    houses = len({r for r in records["scan"]})
    print(
        f"\n{args.episodes} find-the-object episodes in {houses} procedural houses (seed {args.seed}), "
        f"built from the shipped knowledge base:\n"
    )
    print(format_rows(rows))
    wins = records[records["sr"] > 0]
    episode = int(wins["episode"].iloc[0]) if len(wins) else 0
    env = environment(RunSpec("house", "knowledge", env_kwargs, seed=args.seed))
    info = _rollout(env, make_planner("knowledge"), episode, args.seed)
    print(
        f"\n{time.perf_counter() - start:.1f} s; trajectory of episode {episode} -> "
        f"{_draw(env, info, args.out, 'knowledge')}"
    )
    return 0
