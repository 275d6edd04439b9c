"""HSPNav's top-down semantic map (Sec. III-A): back-projection of depth + labels, Alg. 1 fusion, egocentric crops.

The map keeps, per 0.05 m cell, the top-3 labels with their confidences and an observed mask (not K + 1
dense channels); :meth:`SemanticMap.crop` gives the K + 1-channel egocentric crop (class confidences and
an "unknown" channel) rotated to the heading, 128 × 128 as HSPNav's local map.

One frame: every pixel's ray (depth is the distance along the ray, in metres; ``inf`` beyond range) meets
the world at a point; the point's cell receives the pixel's top-3 (label, confidence). Of several pixels
in one cell, the most confident top-1 wins. The frame's cells are then fused into the map with
:func:`fuse_sets` — HSPNav's Alg. 1 vectorised over cells (the scalar version and the reading of the
algorithm are :mod:`kgnav.graph.semantic_fusion`). numpy only.

Conventions: world x east, y north, z up; a pose is ``(x, y, θ)`` with θ the heading counter-clockwise
from +x; map cell ``(row, col)`` covers ``y ∈ [origin_y + row·res, …)``, ``x ∈ [origin_x + col·res, …)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError, DataFormatError

from .semantic_fusion import HSPNAV_ALPHA, HSPNAV_CLASSES, SEMANTIC_TOP_K

__all__ = [
    "LOCAL_MAP",
    "MAP_RESOLUTION",
    "Camera",
    "SemanticMap",
    "egocentric_cells",
    "fuse_sets",
    "pixel_offset",
    "subgoal_point",
]

MAP_RESOLUTION = 0.05
"""Cell size (m) of kgnav's semantic maps (HSPNav's maps at 5 cm, as SSCNav's)."""
LOCAL_MAP = 128
"""HSPNav's local map: a 128 × 128 egocentric crop."""

F32 = NDArray[np.float32]
I16 = NDArray[np.int16]


@dataclass(frozen=True)
class Camera:
    """A pinhole RGB-D + semantic camera (HSPNav's setup: HFOV 90°, 1.25 m high, 0.5-5.0 m; 160 × 120 on CPU).

    Attributes:
        width: Pixels across (HSPNav renders 640 × 480; 160 × 120 here for CPU).
        height: Pixels down.
        hfov: Horizontal field of view in degrees.
        camera_height: Height of the optical centre above the floor (m).
        range_min: Nearest measured depth (m).
        range_max: Farthest measured depth (m); beyond it depth is ``inf``.
    """

    width: int = 160
    height: int = 120
    hfov: float = 90.0
    camera_height: float = 1.25
    range_min: float = 0.5
    range_max: float = 5.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ConfigError("resolution", f"{self.width}x{self.height}", fix="a positive width and height")
        if not 0.0 < self.hfov < 180.0:
            raise ConfigError("hfov", self.hfov, fix="a field of view in (0, 180) degrees")
        if not 0.0 <= self.range_min < self.range_max:
            raise ConfigError("range_min", self.range_min, fix=f"0 <= range_min < range_max ({self.range_max})")

    @property
    def focal(self) -> float:
        """Focal length in pixels: (W / 2) / tan(HFOV / 2)."""
        return (self.width / 2) / math.tan(math.radians(self.hfov) / 2)

    def rays(self) -> F32:
        """``(H, W, 3)`` unit ray directions in the camera frame (x right, y down, z forward)."""
        u = (np.arange(self.width) + 0.5 - self.width / 2) / self.focal
        v = (np.arange(self.height) + 0.5 - self.height / 2) / self.focal
        x, y = np.meshgrid(u, v)
        r = np.stack([x, y, np.ones_like(x)], axis=-1)
        out: F32 = (r / np.linalg.norm(r, axis=-1, keepdims=True)).astype(np.float32)
        return out


def fuse_sets(
    l1: I16,
    c1: F32,
    l2: I16,
    c2: F32,
    classes: int = HSPNAV_CLASSES,
    alpha: float = HSPNAV_ALPHA,
    k: int = SEMANTIC_TOP_K,
    renormalise: bool = True,
) -> tuple[I16, F32]:
    """HSPNav Alg. 1 over N cells at once: top-k ``(N, k)`` label ids (``-1`` empty) and confidences.

    Same result as :func:`kgnav.graph.semantic_fusion.bayesian_fusion` cell by cell (tested), over label ids
    ``0 .. classes − 1``. Works on the (at most 2k) candidate labels of each cell, never on K dense channels:
    the j-th label (in order) that set 2 names and set 1 lacks gets α (1 − α)^j × set 1's left-over mass
    (Alg. 1 lines 10-13 unrolled), and the same the other way.
    """
    l1, l2 = np.ascontiguousarray(l1.T), np.ascontiguousarray(l2.T)  # (k, N): numpy reduces leading axes fast
    ok1, ok2 = l1 >= 0, l2 >= 0
    c1 = np.where(ok1, c1.T, 0.0)
    c2 = np.where(ok2, c2.T, 0.0)
    rest1 = np.clip(1.0 - c1.sum(0), 0.0, None)
    rest2 = np.clip(1.0 - c2.sum(0), 0.0, None)
    same = (l1[:, None] == l2[None, :]) & ok1[:, None] & ok2[None, :]  # (k1, k2, N)
    only2 = ok2 & ~same.any(axis=0)
    only1 = ok1 & ~same.any(axis=1)
    decay = 1.0 - alpha
    fill1 = alpha * rest1 * decay ** (np.cumsum(only2, axis=0) - 1)
    fill2 = alpha * rest2 * decay ** (np.cumsum(only1, axis=0) - 1)
    b_of_1 = np.where(only1, fill2, (same * c2[None, :]).sum(1))
    p = np.concatenate([c1 * b_of_1, np.where(only2, fill1 * c2, 0.0)], axis=0)  # (k1 + k2, N)
    cand = np.concatenate([l1, l2], axis=0).astype(np.int64)
    valid = np.concatenate([ok1, only2], axis=0)
    if renormalise:
        left1 = rest1 * decay ** only2.sum(0)
        left2 = rest2 * decay ** only1.sum(0)
        unnamed = classes - valid.sum(0)
        total = (p * valid).sum(0) + np.where(unnamed > 0, left1 * left2 / np.maximum(unnamed, 1), 0.0)
        dead = total <= 0
        if dead.any():
            mean = np.concatenate([c1 + (same * c2[None, :]).sum(1), np.where(only2, c2, 0.0)], axis=0)
            p[:, dead] = 0.5 * mean[:, dead]
            total[dead] = 1.0
        p = p / total
    p = np.where(valid, p, -1.0).T
    cand = cand.T
    order = _rank(p, cand, k)
    conf = np.take_along_axis(p, order, axis=1)
    labels = np.where(conf > 0, np.take_along_axis(cand, order, axis=1), -1).astype(np.int16)
    return labels, np.where(conf > 0, conf, 0).astype(np.float32)


def _rank(p: NDArray[np.floating[Any]], labels: NDArray[np.int64], k: int) -> NDArray[np.int64]:
    """Column order of the ``k`` largest ``p`` per row, ties by the smaller label (as the scalar version)."""
    key = -p * 1e6 - 1e-3 * labels  # one stable sort key: confidence first, then label id
    out: NDArray[np.int64] = np.argsort(key, axis=1, kind="stable")[:, :k]
    return out


def egocentric_cells(
    pose: tuple[float, float, float],
    size: int,
    origin: tuple[float, float],
    resolution: float,
    shape: tuple[int, int],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """The map cell under each cell of a ``size × size`` egocentric crop: rows, cols (0 outside) and inside.

    Row 0 is ahead of the robot, the centre column its position, one crop cell per map cell (nearest).
    """
    x0, y0, theta = pose
    half = size / 2
    ahead = (half - np.arange(size) - 0.5) * resolution  # rows: ahead positive at the top
    side = (np.arange(size) + 0.5 - half) * resolution  # cols: to the right positive
    f, r = np.meshgrid(ahead, side, indexing="ij")
    c, s = math.cos(theta), math.sin(theta)
    col = np.floor((x0 + f * c + r * s - origin[0]) / resolution).astype(np.int64)
    row = np.floor((y0 + f * s - r * c - origin[1]) / resolution).astype(np.int64)
    inside = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
    return np.where(inside, row, 0), np.where(inside, col, 0), inside


def pixel_offset(row: Any, col: Any, size: int) -> tuple[Any, Any]:
    """``(ahead, right)`` of local-map pixel ``(row, col)`` from the robot at the centre, in cells.

    :meth:`SemanticMap.crop`'s layout: row 0 ahead of the robot, columns to its right. Scalars or arrays.
    """
    return size / 2 - row - 0.5, col + 0.5 - size / 2


def subgoal_point(
    pose: tuple[float, float, float], row: int, col: int, size: int, step: float
) -> tuple[float, float, float]:
    """HSPNav eqs. 5-6: the world sub-goal ``(x, y, β)`` of pixel ``(row, col)`` of a ``size``-cell local map.

    β is the world direction from the map's centre (the robot) to the pixel's centre, and the sub-goal is
    ``step`` metres along it. Eq. 5 writes β = arctan(|Δy| / |Δx|), which folds every direction into the
    first quadrant; we read it as ``atan2(Δy, Δx)`` (what eq. 6 needs to point back or left). The local map
    is :meth:`SemanticMap.crop`'s: row 0 ahead of the robot, columns to its right.
    """
    ahead, right = pixel_offset(row, col, size)
    x, y, theta = pose
    c, s = math.cos(theta), math.sin(theta)
    beta = math.atan2(ahead * s - right * c, ahead * c + right * s)
    return x + step * math.cos(beta), y + step * math.sin(beta), beta


class SemanticMap:
    """A global top-down map of top-3 (label, confidence) per cell; see the module docstring.

    Args:
        shape: ``(rows, cols)`` cells.
        origin: World ``(x, y)`` of cell (0, 0)'s corner.
        resolution: Metres per cell.
        classes: K, the label ids ``0 .. K − 1`` (the crop adds HSPNav's "unknown" channel: K + 1).
        camera: The camera frames come from.
    """

    def __init__(
        self,
        shape: tuple[int, int],
        origin: tuple[float, float] = (0.0, 0.0),
        resolution: float = MAP_RESOLUTION,
        classes: int = HSPNAV_CLASSES,
        camera: Camera | None = None,
    ) -> None:
        if resolution <= 0 or min(shape) <= 0:
            raise ConfigError("resolution", resolution, fix="a positive cell size and map shape")
        self.shape, self.origin, self.resolution, self.classes = shape, origin, resolution, classes
        self.camera = camera or Camera()
        self.labels: I16 = np.full((*shape, SEMANTIC_TOP_K), -1, np.int16)
        self.conf: F32 = np.zeros((*shape, SEMANTIC_TOP_K), np.float32)
        self.observed = np.zeros(shape, bool)
        self._rays = self.camera.rays()
        n = shape[0] * shape[1]
        self._scratch = (np.zeros(n, np.float32), np.zeros(n, np.int64))

    def cells(self, depth: F32, pose: tuple[float, float, float]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Flat cell index of each pixel's point, and which pixels land in range and on the map."""
        cam = self.camera
        if depth.shape != (cam.height, cam.width):
            raise DataFormatError(
                f"depth of shape {depth.shape}", source="depth", fix=f"a {cam.height} x {cam.width} frame"
            )
        if np.isnan(depth).any():
            raise DataFormatError("NaN depth", source="depth", fix="inf beyond range, never NaN")
        x0, y0, theta = pose
        ray = self._rays
        # camera frame -> world: forward (cos θ, sin θ, 0), right (sin θ, −cos θ, 0), down (0, 0, −1)
        c, s = math.cos(theta), math.sin(theta)
        ok = np.isfinite(depth) & (depth >= cam.range_min) & (depth <= cam.range_max)
        d = np.where(ok, depth, 0.0)
        px = x0 + d * (ray[..., 2] * c + ray[..., 0] * s)
        py = y0 + d * (ray[..., 2] * s - ray[..., 0] * c)
        col = np.floor((px - self.origin[0]) / self.resolution)
        row = np.floor((py - self.origin[1]) / self.resolution)
        ok &= (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        flat = np.where(ok, row * self.shape[1] + col, 0).astype(np.int64)
        return flat, ok

    def integrate(self, depth: F32, labels: I16, conf: F32, pose: tuple[float, float, float]) -> int:
        """Project one frame (``labels``/``conf``: ``(H, W, 3)`` top-3 per pixel) and fuse it; returns cells touched.

        Raises:
            DataFormatError: NaN depth, a frame of another size, or confidences outside [0, 1] / summing above 1.
        """
        total = conf[..., 0] + conf[..., 1] + conf[..., 2] if conf.shape[-1] == SEMANTIC_TOP_K else conf.sum(-1)
        if not (conf.min() >= 0 and conf.max() <= 1 and total.max() <= 1 + 1e-5):  # NaN fails them too
            raise DataFormatError(
                "confidences outside [0, 1] or summing above 1",
                source="frame",
                fix="each pixel's top-3 confidences lie in [0, 1] and sum to at most 1",
            )
        if labels.size and int(labels.max()) >= self.classes:
            raise DataFormatError(
                f"label id {int(labels.max())}",
                source="frame",
                fix=f"ids below the map's {self.classes} classes (its classes=)",
            )
        flat, ok = self.cells(depth, pose)
        idx = np.flatnonzero(ok.ravel())
        if idx.size == 0:
            return 0
        cells = flat.ravel()[idx]
        top1 = conf.reshape(-1, conf.shape[-1])[idx, 0].astype(np.float32)
        # per cell, its most confident pixel (the earliest of equals): scatter-max, then a last-write-wins
        # scatter in reverse pixel order, on map-sized scratch buffers (no sort over the frame's pixels)
        best, win = self._scratch
        best[cells] = -1.0
        np.maximum.at(best, cells, top1)
        top = top1 == best[cells]
        cells, idx = cells[top], idx[top]
        win[cells[::-1]] = idx[::-1]
        first = win[cells] == idx
        cells, idx = cells[first], idx[first]
        new_l = labels.reshape(-1, labels.shape[-1])[idx].astype(np.int16)
        new_c = conf.reshape(-1, conf.shape[-1])[idx].astype(np.float32)
        map_l = self.labels.reshape(-1, SEMANTIC_TOP_K)
        map_c = self.conf.reshape(-1, SEMANTIC_TOP_K)
        seen = self.observed.ravel()[cells]
        fused_l, fused_c = new_l.copy(), new_c.copy()
        if seen.any():
            fl, fc = fuse_sets(map_l[cells[seen]], map_c[cells[seen]], new_l[seen], new_c[seen], self.classes)
            fused_l[seen], fused_c[seen] = fl, fc
        map_l[cells], map_c[cells] = fused_l, fused_c
        self.observed.ravel()[cells] = True
        return int(cells.size)

    def crop(self, pose: tuple[float, float, float], size: int = LOCAL_MAP) -> F32:
        """The ``(K + 1, size, size)`` egocentric crop: class confidences, channel K = unknown (unobserved).

        Row 0 is ahead of the robot, the centre column its position; nearest-cell sampling.
        """
        rr, cc, inside = egocentric_cells(pose, size, self.origin, self.resolution, self.shape)
        out = np.zeros((self.classes + 1, size, size), np.float32)
        flat = rr * self.shape[1] + cc  # one flat read (a (row, col) fancy index is 3x slower)
        seen = inside & self.observed.ravel().take(flat)
        labels = self.labels.reshape(-1, SEMANTIC_TOP_K).take(flat, axis=0)
        conf = self.conf.reshape(-1, SEMANTIC_TOP_K).take(flat, axis=0)
        for slot in range(SEMANTIC_TOP_K):
            lab = labels[..., slot]
            ok = seen & (lab >= 0)
            i, j = np.nonzero(ok)
            out[lab[ok], i, j] = conf[..., slot][ok]
        out[self.classes][~seen] = 1.0
        return out

    def pooled_ids(self, pose: tuple[float, float, float], size: int = LOCAL_MAP, pool: int = 2) -> NDArray[np.uint8]:
        """``crop(pose, size)`` average-pooled ``pool × pool`` and argmaxed over its K + 1 channels, without the crop.

        Equal bit for bit to ``(sum of the pool² strided crops, rows before columns).argmax(0)`` (the same
        float32 sums in the same order, the first of equal maxima), computed on ``(size / pool)²`` cells with
        the channels last and the map read by flat index: the dense ``(K + 1, size, size)`` crop and its
        strided reduction cost 3 ms a step.
        """
        if size <= 0 or size % pool:
            raise ConfigError("size", size, fix=f"a positive multiple of the pooling ({pool})")
        k, m, parts = self.classes, size // pool, pool * pool
        rr, cc, inside = egocentric_cells(pose, size, self.origin, self.resolution, self.shape)
        # part q = dc · pool + dr holds crop cells (pool·i + dr, pool·j + dc): the order of the strided sums
        flat = (rr * self.shape[1] + cc).reshape(m, pool, m, pool).transpose(3, 1, 0, 2).reshape(parts, m * m)
        ok_in = inside.reshape(m, pool, m, pool).transpose(3, 1, 0, 2).reshape(parts, m * m)
        seen = ok_in & self.observed.ravel().take(flat)
        labels = self.labels.reshape(-1, SEMANTIC_TOP_K).take(flat, axis=0)  # (parts, m², 3)
        conf = self.conf.reshape(-1, SEMANTIC_TOP_K).take(flat, axis=0)
        values = np.zeros((parts, m * m, k + 1), np.float32)
        base = np.arange(parts * m * m).reshape(parts, m * m) * (k + 1)
        for slot in range(SEMANTIC_TOP_K):  # later slots overwrite, as in `crop`
            lab = labels[..., slot]
            ok = seen & (lab >= 0)
            values.ravel()[(base + lab)[ok]] = conf[..., slot][ok]
        values[..., k][~seen] = 1.0
        total = values[0]
        for q in range(1, parts):
            total = total + values[q]
        out: NDArray[np.uint8] = total.argmax(-1).reshape(m, m).astype(np.uint8)
        return out
