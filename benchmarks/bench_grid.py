"""SF-ODNav grid worlds: rendering every state in every appearance, and the all-pairs evaluation.

Targets (the SF-ODNav issue): environment 1 with 4 variants renders in at most 20 s and holds at most
200 MB; every (start, goal) pair evaluated (greedy Q = ψᵀψ(g, stay) from precomputed 512-d ψ, every
start rolled out at once) in at most 60 s on environment 1 (5.6M pairs) and 120 s on environment 2
(11.4M), within 2 GB. ψ here is random: the timing does not depend on what was learned.

Then how place-discriminative the renders are (issue 41): the share of each state's 10 nearest raw-pixel
neighbours within 3 cells (target ≥ 0.8) and exact successor features' OSR on raw, centred pixels and
one-hot states (``bound_rows``), over all pairs and over the pairs farther than 3 cells.

Run: ``python benchmarks/bench_grid.py [--variants 4] [--max-steps 100]``
"""

from __future__ import annotations

import argparse
import resource
import time

import torch
from _common import table

from kgnav.envs.grid_env import layout
from kgnav.envs.grid_images import GridImages, ImageConfig
from kgnav.systems.sfodnav.pairs import bound_rows, greedy_actions, roll_all


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--variants", type=int, default=4)
    p.add_argument("--max-steps", type=int, default=100)
    args = p.parse_args()
    rows = []
    for name in ("env1", "env2"):
        world = layout(name)
        t0 = time.perf_counter()
        images = GridImages(world, config=ImageConfig(variants=args.variants)).every_variant()
        elapsed = time.perf_counter() - t0
        rows.append([name, world.num_states, args.variants, f"{elapsed:.1f}", f"{images.nbytes / 2**20:.0f}"])
    print(f"## Rendering every state x {args.variants} appearances (96 x 32 RGB; target env1 <= 20 s, <= 200 MB)\n")
    print(table(["world", "states", "variants", "s", "MB"], rows))
    rows = []
    for name, target in (("env1", 60), ("env2", 120)):
        world = layout(name)
        torch.manual_seed(0)
        psi = torch.randn(world.num_states, 4, 512)
        t0 = time.perf_counter()
        actions = greedy_actions(psi)
        t1 = time.perf_counter()
        result = roll_all(world, actions, max_steps=args.max_steps)
        t2 = time.perf_counter()
        s = result.summary(world)
        rows.append(
            [
                name,
                f"{s['pairs']:,.0f}",
                f"{t1 - t0:.1f}",
                f"{t2 - t1:.1f}",
                f"{t2 - t0:.1f}",
                target,
                f"{100 * s['osr']:.1f}",
                f"{100 * s['timeout']:.1f}",
                f"{100 * s['invalid']:.1f}",
            ]
        )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # the all-pairs evaluation's, before the bounds
    world = layout("env1")
    bounds = bound_rows(world, GridImages(world).all(), max_steps=args.max_steps)
    print(
        f"\n## All pairs, random 512-d ψ, {args.max_steps}-step limit (peak resident memory {peak:,.0f} MB; target 2 GB)\n"
    )
    print(
        table(
            ["world", "pairs", "greedy s", "rollout s", "total s", "target s", "OSR %", "timeout %", "invalid %"], rows
        )
    )
    print(
        "\n## Table I floor and ceiling on env1: exact successor features (gamma 0.95) on pixels and one-hot states"
        " (10-NN locality: target >= 0.8 on raw pixels)\n"
    )
    print(
        table(
            ["features", "10-NN locality", "OSR %", "OSR far %", "PR", "timeout %", "invalid %"],
            [
                [
                    k,
                    f"{v['locality']:.3f}",
                    f"{100 * v['osr']:.2f}",
                    f"{100 * v['osr_far']:.2f}",
                    f"{v['pr']:.3f}",
                    f"{100 * v['timeout']:.2f}",
                    f"{100 * v['invalid']:.2f}",
                ]
                for k, v in bounds.items()
            ],
        )
    )


if __name__ == "__main__":
    main()
