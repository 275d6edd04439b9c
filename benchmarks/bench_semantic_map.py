"""HSPNav's semantic mapping step against its target: projection + Alg. 1 fusion ≤ 3 ms per 160 × 120 frame.

A synthetic room (walls 2-6 m away, a floor, random top-3 labels per pixel) seen from poses along a
walk: the first frame fills empty cells, later frames fuse into cells seen before (the costly path).
Medians of repeated frames; numpy only. Run: ``python benchmarks/bench_semantic_map.py``
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
from _common import table

from kgnav.graph.semantic_map import Camera, SemanticMap


def frame(cam: Camera, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rays = cam.rays()
    walls = rng.uniform(2.0, 6.0)
    depth = (walls / np.maximum(rays[..., 2], 1e-3)).astype(np.float32)
    floor = rays[..., 1] > 0  # rays below the horizon meet the floor at h / sin(elevation)
    depth[floor] = np.minimum(depth[floor], cam.camera_height / rays[..., 1][floor])
    depth[depth > cam.range_max] = np.inf
    labels = rng.integers(0, 40, (cam.height, cam.width, 3)).astype(np.int16)
    raw = rng.random((cam.height, cam.width, 4)).astype(np.float32)
    conf = np.sort(raw[..., :3] / raw.sum(-1, keepdims=True), axis=-1)[..., ::-1].copy()
    return depth, labels, conf


def main() -> None:
    rng = np.random.default_rng(0)
    cam = Camera()
    m = SemanticMap((600, 600), origin=(-15.0, -15.0), camera=cam)
    frames = [frame(cam, rng) for _ in range(40)]
    first = []
    later = []
    for k, (depth, labels, conf) in enumerate(frames):
        pose = (0.1 * (k % 5), 0.0, math.radians(10 * (k % 3)))
        t0 = time.perf_counter()
        m.integrate(depth, labels, conf, pose)
        (first if k == 0 else later).append(1e3 * (time.perf_counter() - t0))
    crop = []
    for k in range(20):
        t0 = time.perf_counter()
        m.crop((0.0, 0.0, math.radians(5 * k)))
        crop.append(1e3 * (time.perf_counter() - t0))
    med = statistics.median(later)
    rows = [("project + fuse, frame into seen cells", med, 3.0, "yes" if med <= 3.0 else "NO"),
            ("project, frame into an empty map", first[0], float("nan"), ""),
            ("128 x 128 egocentric crop (41 channels)", statistics.median(crop), float("nan"), "")]  # fmt: skip
    print(table(("what", "median ms", "target ms", "within"), rows))


if __name__ == "__main__":
    main()
