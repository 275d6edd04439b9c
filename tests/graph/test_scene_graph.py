"""HSPNav's GSP: components as nodes, mean-shift centres, contours, VG edges under both distance rules."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kgnav.graph.scene_graph import GSP_D_MAX_CODE, GSP_D_MAX_PAPER, build_scene_graph, node_features

NAMES = ["floor", "wall", "bed", "table", "chair", "lamp"]
RELATIONS = {"chair": {"table": {"near": 12.0, "at": 4.0}}, "lamp": {"table": {"on": 2.0}}, "bed": {}}


def _map() -> np.ndarray:
    m = np.zeros((200, 200), np.int64)  # 10 m x 10 m at 5 cm, floor
    m[40:80, 40:80] = 3  # table 2 m square, centre (3.0, 3.0)
    m[40:80, 90:100] = 4  # chair 0.5 m x 2 m, centre (4.75, 3.0): 1.75 m from the table
    m[150:160, 150:160] = 4  # a second, smaller chair far away
    m[10:14, 10:14] = 5  # a lamp of 16 cells: below min_cells
    m[100:101, :] = 1
    return m


def test_nodes_centres_and_contours() -> None:
    g = build_scene_graph(_map(), NAMES, RELATIONS, resolution=0.05, ignore=(0, 1))
    assert [NAMES[c] for c in g.classes] == ["table", "chair", "chair"]  # largest first, the small lamp dropped
    assert np.allclose(g.centres[0], (3.0, 3.0), atol=0.05) and np.allclose(g.centres[1], (4.75, 3.0), atol=0.05)
    assert g.contours.shape == (3, 20, 2)
    # contour points lie on the table's boundary square
    c = g.contours[0]
    on_edge = np.minimum(np.abs(c - 2.0), np.abs(c - 4.0)).min(axis=1)
    assert (on_edge <= 0.05 + 1e-9).all()


def test_edges_need_a_relation_count_above_3_and_the_distance_rule() -> None:
    embed = lambda p: np.full(4, len(p), np.float32)  # noqa: E731
    paper = build_scene_graph(_map(), NAMES, RELATIONS, ignore=(0, 1), d_max=GSP_D_MAX_PAPER, embed=embed)
    code = build_scene_graph(_map(), NAMES, RELATIONS, ignore=(0, 1), d_max=GSP_D_MAX_CODE, embed=embed)
    assert paper.edges.shape == (2, 0)  # table-chair centres are 1.75 m apart: no edge at 1.0 m
    assert {tuple(e) for e in code.edges.T} == {(0, 1), (1, 0)}  # the far chair is > 5 m away
    assert np.allclose(code.edge_attr[0], [1.75, 12.0, 4, 4, 4, 4], atol=0.06) and code.predicates[0] == "near"


def test_hspnav_relations_on_a_large_map(knowledge_data_dir: Path) -> None:
    rels = json.loads((knowledge_data_dir / "hspnav_vg_relations" / "matterport3D_rels.json").read_text())
    rng = np.random.default_rng(0)
    names = ["floor", "wall", *sorted(rels)]
    m = np.zeros((600, 600), np.int64)
    for _ in range(60):  # 60 objects of random classes and sizes
        r, c = rng.integers(0, 560, 2)
        h, w = rng.integers(8, 40, 2)
        m[r : r + h, c : c + w] = rng.integers(2, len(names))
    g = build_scene_graph(m, names, rels, ignore=(0, 1), d_max=GSP_D_MAX_CODE)  # speed: bench_semantic_map.py
    assert 0 < g.num_nodes <= 125 and g.edges.shape[1] > 0
    assert (g.edge_attr[:, 1] > 3).all() and (g.edge_attr[:, 0] < GSP_D_MAX_CODE).all()


def _reference_graph(
    labels: np.ndarray, min_cells: int, max_nodes: int, res: float, origin: tuple[float, float], n: int = 20
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The GSP's nodes written plainly, component by component over the whole map (what the build vectorises)."""
    import scipy.ndimage as ndi

    comps = []
    for k in range(2, int(labels.max()) + 1):
        comp, count = ndi.label(labels == k, structure=np.ones((3, 3), bool))
        comps += [(int((comp == j).sum()), k, comp == j) for j in range(1, count + 1) if (comp == j).sum() >= min_cells]
    comps = sorted(comps, key=lambda c: -c[0])[:max_nodes]
    centres, contours = [], []
    for _, _, mask in comps:
        rows, cols = np.nonzero(mask)
        pts = np.stack([rows + 0.5, cols + 0.5], axis=1) * res
        centre = pts.mean(axis=0)
        for _ in range(20):  # flat-kernel mean shift, 0.5 m
            near = ((pts - centre) ** 2).sum(axis=1) <= 0.25
            if near.all() or not near.any():
                centre = pts[near].mean(axis=0) if near.all() else centre
                break
            moved = pts[near].mean(axis=0)
            done = np.abs(moved - centre).sum() < 1e-4
            centre = moved
            if done:
                break
        ring = mask & ~ndi.binary_erosion(mask, np.ones((3, 3), bool), border_value=0)
        r, c = np.nonzero(ring)
        r, c = r + 0.5, c + 0.5
        rc = centre / res
        order = np.argsort(np.round(np.arctan2(r - rc[0], c - rc[1]), 9), kind="stable")
        p = np.stack([r[order], c[order]], axis=1)
        steps = np.hypot(*np.diff(p, axis=0, append=p[:1]).T)
        along = np.concatenate([[0.0], np.cumsum(steps)[:-1]])
        at = np.linspace(0.0, along[-1] + steps[-1], n, endpoint=False)
        picked = p[np.clip(np.searchsorted(along, at, side="right") - 1, 0, len(p) - 1)] * res
        centres.append((origin[0] + centre[1], origin[1] + centre[0]))
        contours.append(np.stack([origin[0] + picked[:, 1], origin[1] + picked[:, 0]], axis=1))
    return [c[1] for c in comps], np.array(centres), np.array(contours)


def test_the_build_matches_a_plain_component_by_component_reference() -> None:
    """Blobs that touch diagonally, wrap around each other and overflow ``max_nodes``; unknown cells."""
    rng = np.random.default_rng(3)
    m = np.full((240, 240), -1, np.int64)
    for _ in range(90):
        r, c = rng.integers(0, 220, 2)
        h, w = rng.integers(6, 30, 2)
        m[r : r + h, c : c + w] = rng.integers(0, len(NAMES))
    m[50:120, 150:160] = m[50:60, 150:220] = m[110:120, 150:220] = 4  # a C-shaped chair: points at one angle
    m[rng.random(m.shape) < 0.03] = -1
    g = build_scene_graph(m, NAMES, RELATIONS, resolution=0.05, origin=(-2.0, 1.0), ignore=(0, 1), max_nodes=25)
    classes, centres, contours = _reference_graph(m, 50, 25, 0.05, (-2.0, 1.0))
    assert g.num_nodes == 25 and g.classes.tolist() == classes
    assert np.allclose(g.centres, centres, atol=1e-9) and np.allclose(g.contours, contours, atol=1e-9)


def test_components_and_boundary_cells_match_ndimage_on_random_maps() -> None:
    """Noisy maps (diagonal touches everywhere, labels below -1, objects on the map's edge, other ignored
    classes): the nodes are ndimage's 8-connected components of each class in its numbering, the largest
    first, and the boundary cells are each class mask less its erosion."""
    import scipy.ndimage as ndi

    from kgnav.graph.scene_graph import _on_boundary

    rng = np.random.default_rng(11)
    eight = np.ones((3, 3), bool)
    for t in range(40):
        h, w = (int(x) for x in rng.integers(1, 60, 2))
        m = rng.integers(-3, 7, (h, w))
        if t % 2:  # blocks: long runs, rows that touch only at a corner
            m = np.kron(m, np.ones((2, 3), np.int64))
        ignore, min_cells, max_nodes = (
            [(0, 1), (), (3,), (2, 5)][t % 4],
            int(rng.integers(1, 9)),
            int(rng.integers(1, 60)),
        )
        g = build_scene_graph(
            m, [f"c{k}" for k in range(7)], {}, ignore=ignore, min_cells=min_cells, max_nodes=max_nodes
        )
        comps = []
        for k in sorted(set(range(7)) - set(ignore)):
            comp, count = ndi.label(m == k, structure=eight)
            sizes = np.bincount(comp.ravel(), minlength=count + 1)[1:]
            comps += [(int(sizes[j]), k) for j in range(count) if sizes[j] >= min_cells]
        comps = sorted(comps, key=lambda c: -c[0])[:max_nodes]
        assert g.cells.tolist() == [c[0] for c in comps] and g.classes.tolist() == [c[1] for c in comps]
        values = (np.maximum(m, -1) + 1).ravel()
        cells = np.flatnonzero(values > 0)
        expect = np.zeros(m.shape, bool)
        for k in range(7):
            mask = m == k
            expect |= mask & ~ndi.binary_erosion(mask, eight, border_value=0)
        assert np.array_equal(_on_boundary(values, cells, m.shape[1]), expect.ravel()[cells])


def test_node_features_embed_the_class_and_place_the_node_relative_to_the_robot() -> None:
    from kgnav.knowledge.hspnav import CategoryEmbedding, hashed_embedding

    g = build_scene_graph(_map(), NAMES, RELATIONS, ignore=(0, 1))
    embed = CategoryEmbedding(encoding={"table": np.ones(300, np.float32)}, categories={"lamp": "lighting"})
    x = node_features(g, NAMES, embed, relative_to=(1.0, 1.0))
    assert x.shape == (3, 300 + len(NAMES) + 2 + 40)
    assert (x[0, :300] == 1).all()  # the table's own vector
    assert np.allclose(x[1, :300], hashed_embedding("chair")) and embed.hashed == {"chair"}  # hashed, counted
    assert x[0, 300 + NAMES.index("table")] == 1 and x[0, 300 : 300 + len(NAMES)].sum() == 1
    assert np.allclose(x[0, 306:308], (2.0, 2.0), atol=0.05)  # centre (3, 3) from the robot at (1, 1)
    ring = x[0, 308:].reshape(20, 2)
    assert np.allclose(np.abs(ring).max(axis=1), 1.0, atol=0.06)  # the 2 m table's boundary, about its centre


def test_hspnav_files_read_through_our_categories(knowledge_data_dir: Path) -> None:
    from kgnav.knowledge.hspnav import (
        HSPNAV_CATEGORIES,
        CategoryEmbedding,
        read_categories,
        read_object_encoding,
        read_relations,
    )

    root = str(knowledge_data_dir / "hspnav_vg_relations")
    enc, rels = read_object_encoding(root), read_relations(root)
    assert set(enc) == set(HSPNAV_CATEGORIES) and all(v.shape == (300,) for v in enc.values())
    embed = CategoryEmbedding(enc)
    classes = read_categories()
    assert {"floor", "wall", "dining table", "microwave"} <= set(classes)
    assert (embed("dining table") == enc["table"]).all() and not embed.hashed
    for name in ("microwave", "television"):  # the two names the files spell differently
        assert embed.relation_name(name) in rels


def test_a_bad_category_table(tmp_path: Path) -> None:
    import pytest

    from kgnav.errors import DataFormatError
    from kgnav.knowledge.hspnav import read_categories

    bad = tmp_path / "cats.csv"
    bad.write_text("class,category\nsofa,sofa\nlamp,lamps\n")
    with pytest.raises(DataFormatError, match=r"cats.csv.*line 3|line 3.*cats.csv|'lamps'"):
        read_categories(str(bad))


def test_mean_shift_over_the_window_rows_equals_the_shift_over_every_point() -> None:
    """Bit for bit: the rows outside the window (and its margin) never hold a point within it."""
    from kgnav.graph.scene_graph import _mode

    rng = np.random.default_rng(5)
    for _ in range(40):
        mask = rng.random((rng.integers(5, 80), rng.integers(5, 80))) < rng.uniform(0.2, 0.9)
        rows, cols = np.nonzero(mask)  # row-major, as the build gives a node's cells
        ys, xs = (rows + 0.5) * 0.05, (cols + 0.5) * 0.05
        start = np.array([ys.mean(), xs.mean()])
        centre = start  # the shift written plainly, over every point
        for _ in range(20):
            near = (ys - centre[0]) ** 2 + (xs - centre[1]) ** 2 <= 0.25
            if near.all():
                centre = np.array([ys.mean(), xs.mean()])
                break
            if not near.any():
                break
            moved = np.array([ys[near].mean(), xs[near].mean()])
            if abs(moved[0] - centre[0]) + abs(moved[1] - centre[1]) < 1e-4:
                centre = moved
                break
            centre = moved
        assert _mode(ys, xs, start, 0.5).tobytes() == centre.tobytes()
