"""The non-learned baselines on real REVERIE episodes, scored by the official metric definitions.

Needs the shared data (``$KGNAV_DATA``: mp3d_connectivity and vln_annotations); without it, says so and
returns None. Run: ``python examples/reverie_baselines.py [--split val_unseen] [--episodes 200]``.
"""

from __future__ import annotations

import argparse

from kgnav.eval.runner import RunSpec, run, score
from kgnav.paths import data_root


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]] | None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--split", default="val_seen")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    root = data_root()
    if not (root / "mp3d_connectivity").is_dir() or not (root / "vln_annotations").is_dir():
        print(
            f"no REVERIE data under {root}: set KGNAV_DATA to the folder holding mp3d_connectivity and vln_annotations"
        )
        return None

    table = {}
    for name in ("random", "frontier", "knowledge", "oracle"):
        spec = RunSpec("reverie", name, {"split": args.split}, seed=args.seed)
        result = run(spec, episodes=args.episodes)
        scored = score(spec, result)  # the predictions through kgnav eval's scorer
        table[name] = scored.summary
        s = scored.summary
        print(
            f"{name:>9}: SR {100 * s['sr']:5.1f}  SPL {100 * s['spl']:5.1f}  OSR {100 * s['osr']:5.1f}  "
            f"RGS {100 * s['rgs']:5.1f}  TL {s['tl']:5.2f}"
        )
    return table


if __name__ == "__main__":
    main()
