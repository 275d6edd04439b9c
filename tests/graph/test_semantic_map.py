"""The top-down semantic map: vectorised Alg. 1 equals the scalar one, back-projection geometry, crops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kgnav.errors import ConfigError, DataFormatError
from kgnav.graph.semantic_fusion import bayesian_fusion
from kgnav.graph.semantic_map import Camera, SemanticMap, fuse_sets


def _random_sets(rng: np.random.Generator, n: int, classes: int) -> tuple[np.ndarray, np.ndarray]:
    labels = np.full((n, 3), -1, np.int16)
    conf = np.zeros((n, 3), np.float32)
    for i in range(n):
        k = int(rng.integers(1, 4))
        labels[i, :k] = rng.choice(classes, k, replace=False)
        raw = rng.random(k + 1)
        conf[i, :k] = np.sort(raw[:k] / raw.sum())[::-1]
    return labels, conf


@pytest.mark.parametrize("renormalise", [True, False])
def test_vectorised_fusion_equals_the_scalar_algorithm(renormalise: bool) -> None:
    rng = np.random.default_rng(0)
    l1, c1 = _random_sets(rng, 300, 6)
    l2, c2 = _random_sets(rng, 300, 6)
    fl, fc = fuse_sets(l1, c1, l2, c2, classes=6, renormalise=renormalise)
    for i in range(300):
        a = ([str(x) for x in l1[i] if x >= 0], [float(c) for c, x in zip(c1[i], l1[i], strict=True) if x >= 0])
        b = ([str(x) for x in l2[i] if x >= 0], [float(c) for c, x in zip(c2[i], l2[i], strict=True) if x >= 0])
        labels, conf = bayesian_fusion(a, b, classes=6, renormalise=renormalise)
        got = {str(x): float(c) for x, c in zip(fl[i], fc[i], strict=True) if x >= 0}
        assert got.keys() == set(labels) and all(
            math.isclose(got[k], v, rel_tol=1e-4) for k, v in zip(labels, conf, strict=True)
        )


def test_a_wall_ahead_lands_at_its_distance() -> None:
    cam = Camera()
    m = SemanticMap((200, 200), origin=(-5.0, -5.0), camera=cam)
    rays = cam.rays()
    d = 3.0  # a wall 3 m ahead: each ray's range is d / cos(offset from the optical axis)
    depth = (d / rays[..., 2]).astype(np.float32)
    depth[depth > cam.range_max] = np.inf
    labels = np.full((cam.height, cam.width, 3), -1, np.int16)
    labels[..., 0] = 7
    conf = np.zeros((cam.height, cam.width, 3), np.float32)
    conf[..., 0] = 0.9
    touched = m.integrate(depth, labels, conf, (0.0, 0.0, math.pi / 2))  # facing +y
    rows, cols = np.nonzero(m.observed)
    assert touched > 0 and np.allclose((rows + 0.5) * 0.05 - 5.0, d, atol=0.05)  # y = 3 m
    assert (np.abs((cols + 0.5) * 0.05 - 5.0) <= d + 0.05).all()  # HFOV 90°: |x| <= 3 m
    assert (m.labels[rows, cols, 0] == 7).all() and np.allclose(m.conf[rows, cols, 0], 0.9)
    m.integrate(depth, labels, conf, (0.0, 0.0, math.pi / 2))  # seen twice: more confident
    assert (m.conf[rows, cols, 0] > 0.9).all()
    crop = m.crop((0.0, 0.0, math.pi / 2))
    assert crop.shape == (41, 128, 128)
    ahead = crop[7, 64 - 61, 64]  # 3.0 m = 60 cells ahead of the centre
    assert ahead > 0.9 and crop[40, 64, 64] == 1.0  # under the robot: unobserved


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_of_the_pixels_landing_in_one_cell_the_most_confident_one_counts(dtype: type) -> None:
    cam = Camera()
    rays = cam.rays()
    depth = (3.0 / rays[..., 2]).astype(np.float32)  # a wall 3 m ahead: many pixels per cell
    depth[depth > cam.range_max] = np.inf
    rng = np.random.default_rng(1)
    labels = np.stack([rng.integers(0, 40, depth.shape), np.full(depth.shape, -1), np.full(depth.shape, -1)], -1)
    conf = np.zeros((*depth.shape, 3), dtype)
    conf[..., 0] = rng.uniform(0.1, 0.9, depth.shape)
    m = SemanticMap((200, 200), origin=(-5.0, -5.0), camera=cam)
    m.integrate(depth, labels.astype(np.int16), conf, (0.0, 0.0, math.pi / 2))
    flat, ok = m.cells(depth, (0.0, 0.0, math.pi / 2))
    cells, top = flat[ok], conf[..., 0][ok]
    for cell in np.unique(cells)[::7]:
        here = cells == cell
        best = int(np.argmax(top[here]))  # the first of equals
        r, c = divmod(int(cell), 200)
        assert m.labels[r, c, 0] == labels[..., 0][ok][here][best]
        assert math.isclose(float(m.conf[r, c, 0]), float(top[here][best]), rel_tol=1e-6)
    assert m.observed.sum() == np.unique(cells).size


def test_bad_frames_and_cameras() -> None:
    m = SemanticMap((10, 10))
    cam = m.camera
    shape = (cam.height, cam.width)
    labels = np.zeros((*shape, 3), np.int16)
    with pytest.raises(DataFormatError, match="NaN"):
        m.integrate(np.full(shape, np.nan, np.float32), labels, np.zeros((*shape, 3), np.float32), (0, 0, 0))
    with pytest.raises(DataFormatError, match="confidences"):
        m.integrate(np.ones(shape, np.float32), labels, np.full((*shape, 3), 0.5, np.float32), (0, 0, 0))
    with pytest.raises(DataFormatError, match="label id 40"):
        m.integrate(
            np.ones(shape, np.float32), np.full((*shape, 3), 40, np.int16), np.zeros((*shape, 3), np.float32), (0, 0, 0)
        )
    for bad in ({"hfov": 180.0}, {"width": 0}, {"range_min": 5.0}):
        with pytest.raises(ConfigError):
            Camera(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("theta", [0.0, 0.7, math.pi, -2.2])
def test_pooled_ids_equal_the_pooled_crops_argmax(theta: float) -> None:
    """`pooled_ids` is `crop` → 2 × 2 strided sums → argmax bit for bit: near the map's edge, with unseen
    cells, empty slots, a label repeated in one cell's slots (the later slot's value counts, as in `crop`)
    and ties between classes (the first one wins)."""
    rng = np.random.default_rng(int(abs(theta) * 10) + 5)
    m = SemanticMap((90, 110), (-1.0, -2.0), 0.05, classes=12)
    m.observed[:] = rng.random(m.shape) < 0.7
    m.labels[:] = rng.integers(-1, 12, (*m.shape, 3))
    m.labels[::7, :, 1] = m.labels[::7, :, 0]  # a repeated label in one cell
    m.conf[:] = (rng.integers(0, 4, (*m.shape, 3)) / 8).astype(np.float32)  # coarse values: many ties
    m.conf[::5, ::3] = rng.random((18, 37, 3)).astype(np.float32) / 3
    for pose in ((0.3, 0.4, theta), (-0.9, 2.3, theta), (4.0, -1.9, theta)):  # the last two hang off the map
        crop = m.crop(pose, 64)
        pooled = crop[:, 0::2, 0::2] + crop[:, 1::2, 0::2] + crop[:, 0::2, 1::2] + crop[:, 1::2, 1::2]
        ids = m.pooled_ids(pose, 64)
        assert ids.dtype == np.uint8 and ids.shape == (32, 32)
        assert np.array_equal(ids, pooled.argmax(0))
    assert len(np.unique(ids)) > 5  # classes and the unknown channel all appear
    with pytest.raises(ConfigError, match="size"):
        m.pooled_ids((0.0, 0.0, 0.0), 63)
