"""SF-ODNav grid worlds: rendering every state in every appearance variant, time and memory.

Target (the SF-ODNav issue): environment 1 with 4 variants renders in at most 20 s and holds at most
200 MB. Environment 2 (844 cells) is printed beside it.

Run: ``python benchmarks/bench_grid.py [--variants 4]``
"""

from __future__ import annotations

import argparse
import time

from _common import table

from kgnav.envs.grid_env import layout
from kgnav.envs.grid_images import GridImages, ImageConfig


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--variants", type=int, default=4)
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


if __name__ == "__main__":
    main()
