"""HSPNav's perception against its targets, per core.

The ray-cast camera ≥ 150 frames/s, projection + Alg. 1 fusion ≤ 3 ms per 160 × 120 frame, the whole step
(ray-cast, project, fuse, crop) ≥ 60 steps/s, the GSP (HSPNav's object graph) ≤ 10 ms on a 600 × 600 map;
and HSPNav's 64 × 64 local category ids from the crop against :meth:`SemanticMap.pooled_ids`, side by side.

Fusion: a synthetic room (walls 2-6 m away, a floor, random top-3 labels per pixel) seen from poses along
a walk: the first frame fills empty cells, later frames fuse into cells seen before (the costly path).
Camera and whole step: a 20 m × 20 m raster with walls, a door gap and boxes. GSP: 600 × 600 windows of
20 procedural houses' label maps (180 classes), Visual Genome relations through our categories, the
authors' 5 m rule (the most edges). Medians of repeated
frames; numpy only, one thread. Run: ``python benchmarks/bench_semantic_map.py``
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
from _common import table

from kgnav.envs.camera import Raster, Raycaster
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


def world(rng: np.random.Generator) -> Raster:
    """Four walls, an inner wall with a door gap, and 30 boxes, on 5 cm cells."""
    n = 400
    height = np.zeros((n, n), np.float32)
    label = np.full((n, n), -1, np.int16)
    for sl in (np.s_[:4, :], np.s_[-4:, :], np.s_[:, :4], np.s_[:, -4:], np.s_[196:200, :180], np.s_[196:200, 196:]):
        height[sl], label[sl] = 2.5, 1
    for k in range(30):
        r, c = rng.integers(10, n - 30, 2)
        height[r : r + 15, c : c + 15], label[r : r + 15, c : c + 15] = rng.uniform(0.4, 1.8), 2 + k % 38
    return Raster(height, label, 0.05, (-10.0, -10.0), floor_label=0)


def scene_graph_speed(houses: object) -> tuple[float, int, int]:
    """Median ms of HSPNav's GSP over 600 x 600 windows of 20 house label maps (VG relations when present)."""
    from kgnav.envs.house_raster import house_raster
    from kgnav.errors import DataNotFound
    from kgnav.graph.scene_graph import GSP_D_MAX_CODE, build_scene_graph
    from kgnav.knowledge.hspnav import CategoryEmbedding, read_relations

    try:
        relations = read_relations()
    except DataNotFound:
        relations = {}
    embed = CategoryEmbedding()
    times, nodes, edges = [], [], []
    for h in range(20):
        scene = houses.house(h)  # type: ignore[attr-defined]
        hr = house_raster(scene)
        names = ["floor", "wall", *hr.classes]
        aliases = {n: embed.relation_name(n) for n in names}
        labels = np.full((600, 600), -1, np.int16)  # the semantic map's label type
        window = hr.raster.label[:600, :600]
        labels[: window.shape[0], : window.shape[1]] = window
        t0 = time.perf_counter()
        g = build_scene_graph(labels, names, relations, ignore=(0, 1), aliases=aliases, d_max=GSP_D_MAX_CODE)
        times.append(1e3 * (time.perf_counter() - t0))
        nodes.append(g.num_nodes)
        edges.append(g.edges.shape[1] // 2)
    return statistics.median(times), int(np.median(nodes)), int(np.median(edges))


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
    crop, via_crop, pooled = [], [], []
    for k in range(20):
        pose = (0.0, 0.0, math.radians(5 * k))
        t0 = time.perf_counter()
        c = m.crop(pose)
        crop.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()  # HSPNav's local map the former way: the crop, 2 x 2 sums, argmax
        c = m.crop(pose)
        ids = (c[:, 0::2, 0::2] + c[:, 1::2, 0::2] + c[:, 0::2, 1::2] + c[:, 1::2, 1::2]).argmax(0)
        via_crop.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        same = m.pooled_ids(pose)
        pooled.append(1e3 * (time.perf_counter() - t0))
        assert np.array_equal(ids, same)
    raster = world(rng)
    cast = Raycaster(cam)
    poses = [(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)) for _ in range(40)]
    ray_ms, step_ms = [], []
    world_map = SemanticMap((400, 400), origin=(-10.0, -10.0), camera=cam)
    for pose in poses:
        t0 = time.perf_counter()
        depth, lab = cast(raster, pose)
        ray_ms.append(1e3 * (time.perf_counter() - t0))
        top = np.stack([lab, np.full_like(lab, -1), np.full_like(lab, -1)], axis=-1)
        conf = np.zeros((*lab.shape, 3), np.float32)
        conf[..., 0] = np.where(lab >= 0, 0.9, 0.0)
        world_map.integrate(depth, top, conf, pose)
        world_map.crop(pose)
        step_ms.append(1e3 * (time.perf_counter() - t0))
    ray, whole = statistics.median(ray_ms), statistics.median(step_ms)
    from kgnav.envs import make
    from kgnav.envs.house_raster import geodesic, house_raster

    houses = make("house", episodes=200, per_house=10).tasks  # type: ignore[attr-defined]
    raster_ms, geo_ms = [], []
    for h in range(20):
        scene = houses.house(h)
        t0 = time.perf_counter()
        hr = house_raster(scene)
        raster_ms.append(1e3 * (time.perf_counter() - t0))
        goal = hr.raster.label == 2 + hr.classes.index(scene.objects[0].name)
        t0 = time.perf_counter()
        geodesic(hr.free, goal, hr.raster.resolution)
        geo_ms.append(1e3 * (time.perf_counter() - t0))
    gsp_ms, nodes, edges = scene_graph_speed(houses)
    med = statistics.median(later)
    rows = [
        ("ray-cast camera: frames/s", 1e3 / ray, 150.0, "yes" if 1e3 / ray >= 150 else "NO"),
        ("whole step (cast, project, fuse, crop): steps/s", 1e3 / whole, 60.0, "yes" if 1e3 / whole >= 60 else "NO"),
        ("project + fuse, frame into seen cells: ms", med, 3.0, "yes" if med <= 3.0 else "NO"),
        (
            "house raster at 0.05 m: ms",
            statistics.median(raster_ms),
            20.0,
            "yes" if statistics.median(raster_ms) <= 20 else "NO",
        ),
        (
            "geodesic field per (house, goal): ms",
            statistics.median(geo_ms),
            500.0,
            "yes" if statistics.median(geo_ms) <= 500 else "NO",
        ),
        (
            f"GSP build, 600 x 600 house map ({nodes} nodes, {edges} edges): ms",
            gsp_ms,
            10.0,
            "yes" if gsp_ms <= 10 else "NO",
        ),
        ("project, the first frame into an empty map (cold): ms", first[0], float("nan"), ""),
        ("128 x 128 egocentric crop (41 channels): ms", statistics.median(crop), float("nan"), ""),
        ("64 x 64 local ids: crop, 2 x 2 sums, argmax: ms", statistics.median(via_crop), float("nan"), ""),
        (
            f"64 x 64 local ids: pooled_ids (the same ids; "
            f"{statistics.median(via_crop) / statistics.median(pooled):.1f}x): ms",
            statistics.median(pooled),
            float("nan"),
            "",
        ),
    ]
    print(table(("what", "median", "target", "within"), rows))


if __name__ == "__main__":
    main()
