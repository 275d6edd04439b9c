"""Environments and planners: house statistics vs the real scans, throughput, parallel speed-up, results.

1. Procedural houses vs the 90 Matterport3D scans: nodes per scene, degree, edge lengths; generation time.
2. Throughput per planner on ``house`` and ``reverie``: environment steps/s (planner included, one core,
   episode resets included and excluded) and episodes/s, the median of 3 passes after one warm-up pass
   that builds per-scene tables; a reference timing tells how fast the (shared) machine was.
3. Speed-up of ``kgnav.eval.runner.run`` with 2 processes and with a local 2-CPU Ray cluster over one process.
4. SR / SPL / RGS of random, frontier, knowledge, oracle on REVERIE val_seen and val_unseen (every
   episode) and on houses (scored by the environments' metrics, which equal ``kgnav eval``'s; tested).

Run: ``python benchmarks/bench_envs.py [--episodes 400] [--house-episodes 500] [--no-parallel] [--no-reverie]``
"""

from __future__ import annotations

import argparse
import statistics
import time
import timeit
from typing import Any

import numpy as np
from _common import table

from kgnav.envs.house import HouseGenerator
from kgnav.eval.runner import RunSpec, environment, run
from kgnav.paths import data_root
from kgnav.planners import make_planner

PLANNERS = ("random", "frontier", "knowledge", "oracle")


def graph_stats(graphs: list[Any]) -> list[object]:
    nodes = [g.num_nodes for g in graphs]
    degree = np.concatenate([g.degree() for g in graphs])
    lengths = np.concatenate([g.weights for g in graphs])
    return [
        len(graphs),
        f"{np.mean(nodes):.1f}",
        f"{np.median(nodes):.0f}",
        f"{min(nodes)}-{max(nodes)}",
        f"{degree.mean():.2f}",
        f"{lengths.mean():.2f}",
        f"{np.median(lengths):.2f}",
    ]


def houses_vs_scans(n: int) -> None:
    gen = HouseGenerator()
    gen.generate(0)
    times, houses = [], []
    for seed in range(n):
        t0 = time.perf_counter()
        houses.append(gen.generate(seed))
        times.append(time.perf_counter() - t0)
    rows = [["procedural houses", *graph_stats([h.graph for h in houses])]]
    root = data_root() / "mp3d_connectivity"
    if root.is_dir():
        from kgnav.graph import MatterportScans

        scans = MatterportScans(root)
        rows.insert(0, ["Matterport3D scans", *graph_stats([scans[s] for s in scans])])
    print("## Procedural houses vs real scans\n")
    print(table(["graphs", "n", "nodes mean", "median", "range", "degree", "edge m mean", "median"], rows))
    print(
        f"\nhouse generation: median {1000 * statistics.median(times):.1f} ms, "
        f"p95 {1000 * np.percentile(times, 95):.1f} ms over {n} houses (target < 50 ms)\n"
    )
    object_geometry(houses)


def object_geometry(houses: list[Any]) -> None:
    """How many of the knowledge's spatial relations the sized layout realises within 1.0 m."""
    from kgnav.envs.house_layout import relation_distances

    gaps, kinds = [], []
    for h in houses:
        names, d = relation_distances(h)
        gaps.append(d)
        kinds += names
    d, k = np.vstack(gaps), np.array(kinds)
    rows = [
        [r, int((k == r).sum()), f"{100 * (d[k == r, 0] <= 1).mean():.1f}", f"{100 * (d[k == r, 1] < 1).mean():.1f}"]
        for r in sorted(set(kinds))
    ]
    rows.append(["all", len(d), f"{100 * (d[:, 0] <= 1).mean():.1f}", f"{100 * (d[:, 1] < 1).mean():.1f}"])
    drawn = sum(len(h.objects) + h.dropped for h in houses)
    print(f"## Object layout: relations realised within 1.0 m over {len(houses)} houses (target >= 60 %)\n")
    print(table(["relation", "n", "footprint gap <= 1 m %", "centre distance < 1 m %"], rows))
    print(f"\nobjects left out for want of room: {sum(h.dropped for h in houses)} of {drawn}\n")


def throughput(env_name: str, env_kwargs: dict[str, Any], episodes: int, passes: int) -> list[list[object]]:
    """Per planner: one warm-up pass, then ``passes`` timed passes; the median of each rate.

    Each planner steps the environment inside the wrappers it needs (the oracle: the teacher's signals).
    """
    rows = []
    for name in PLANNERS:
        env = environment(RunSpec(env_name, name, env_kwargs))
        planner = make_planner(name)
        rates: list[tuple[float, float, float]] = []
        for k in range(passes + 1):  # the first pass builds per-scene tables and caches
            steps, t_step, start = 0, 0.0, time.perf_counter()
            for i in range(episodes):
                obs, info = env.reset(seed=i, options={"episode": i})
                planner.reset(info["task"], obs, info, seed=i)
                done = False
                t0 = time.perf_counter()
                while not done:
                    obs, _, terminated, truncated, info = env.step(planner.act(obs, info))
                    steps += 1
                    done = terminated or truncated
                t_step += time.perf_counter() - t0
            total = time.perf_counter() - start
            if k:
                rates.append((steps / total, steps / t_step, episodes / total))
        with_resets, without, per_episode = (statistics.median(r) for r in zip(*rates, strict=True))
        rows.append(
            [
                env_name,
                name,
                episodes,
                steps,
                f"{with_resets:,.0f}",
                f"{without:,.0f}",
                f"{1e6 / without:.1f}",
                f"{per_episode:,.0f}",
            ]
        )
    return rows


def machine_speed() -> str:
    """A reference timing to read the others by (shared machines change speed during a day)."""
    buf = np.zeros(348, np.int8)
    per = min(timeit.repeat(buf.copy, number=200_000, repeat=5)) / 200_000
    return f"reference: copying a 348-byte numpy array takes {1e9 * per:.0f} ns on this machine now"


def parallel(episodes: int) -> None:
    spec = RunSpec("house", "knowledge", {"seed": 0, "episodes": episodes}, seed=0)
    rows = []
    t0 = time.perf_counter()
    base = run(spec)
    serial = time.perf_counter() - t0
    rows.append(["1 process", f"{serial:.2f}", "1.00", "-"])
    t0 = time.perf_counter()
    two = run(spec, workers=2)
    t = time.perf_counter() - t0
    rows.append(["2 processes", f"{t:.2f}", f"{serial / t:.2f}", two.records.equals(base.records)])
    try:
        import ray
    except ImportError:
        rows.append(["Ray", "-", "-", "pip install 'kgnav[distributed]'"])
    else:
        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        started = time.perf_counter() - t0
        t0 = time.perf_counter()
        on_ray = run(spec, workers=2, ray=True)
        t = time.perf_counter() - t0
        ray.shutdown()
        rows.append(
            [
                f"Ray, 2 CPUs (+{started:.1f} s cluster start)",
                f"{t:.2f}",
                f"{serial / t:.2f}",
                on_ray.records.equals(base.records),
            ]
        )
    print(f"## Parallel rollouts: knowledge planner, {episodes} house episodes\n")
    print(table(["mode", "seconds", "speed-up", "same records"], rows))
    print()


def results(house_episodes: int, reverie: bool) -> None:
    settings: list[tuple[str, str, dict[str, Any]]] = [("houses", "house", {"seed": 0, "episodes": house_episodes})]
    if reverie:
        settings = [
            ("REVERIE val_seen", "reverie", {"split": "val_seen"}),
            ("REVERIE val_unseen", "reverie", {"split": "val_unseen"}),
            *settings,
        ]
    rows = []
    for label, env, kwargs in settings:
        for name in PLANNERS:
            s = run(RunSpec(env, name, kwargs, seed=0)).summary
            rows.append(
                [
                    label,
                    name,
                    f"{100 * s['sr']:.1f}",
                    f"{100 * s['spl']:.1f}",
                    f"{100 * s['rgs']:.1f}",
                    f"{100 * s['osr']:.1f}",
                    f"{s['tl']:.2f}",
                ]
            )
    print("## SR / SPL / RGS (%)\n")
    print(table(["episodes", "planner", "SR", "SPL", "RGS", "OSR", "TL m"], rows))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--episodes", type=int, default=400, help="episodes per planner for throughput")
    p.add_argument("--passes", type=int, default=3, help="timed passes per planner (the median is shown)")
    p.add_argument("--houses", type=int, default=200, help="houses for the statistics")
    p.add_argument("--house-episodes", type=int, default=500, help="house episodes for the results table")
    p.add_argument("--parallel-episodes", type=int, default=2000, help="episodes for the speed-up")
    p.add_argument("--no-parallel", action="store_true")
    p.add_argument("--no-reverie", action="store_true", help="skip the real-data parts")
    args = p.parse_args()
    reverie = not args.no_reverie and (data_root() / "vln_annotations").is_dir()
    houses_vs_scans(args.houses)
    rows = throughput("house", {"seed": 0, "episodes": args.episodes}, args.episodes, args.passes)
    if reverie:
        rows += throughput("reverie", {"split": "val_seen"}, args.episodes, args.passes)
    print(f"## Throughput (one core, median of {args.passes} passes; target: frontier >= 20,000 steps/s)\n")
    head = ["env", "planner", "episodes", "steps", "steps/s", "steps/s w/o resets", "us/step", "episodes/s"]
    print(table(head, rows))
    print(f"\n{machine_speed()}\n")
    if not args.no_parallel:
        parallel(args.parallel_episodes)
    results(args.house_episodes, reverie)


if __name__ == "__main__":
    main()
