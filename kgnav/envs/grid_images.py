"""Procedural first-person images of grid-world states: terrain, landmarks in perspective, lighting.

SF-ODNav observes 1280×480 camera frames (resized to 256×96) recorded per (cell, heading). With no
camera here, each state gets a rendered view instead: the cells ahead drawn in perspective with
their terrain textures, landmarks (hydrants, trees, benches) scaled by depth, a sky whose colour
follows seeded lighting, and per-state colour jitter — enough structure for an encoder to learn
that nearby states look alike, small enough (default 96×32) to train on CPU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kgnav.graph.grid import GridWorld, SubWorld

U8 = NDArray[np.uint8]
TERRAINS = np.array([[86, 140, 62], [120, 120, 118], [150, 122, 84], [70, 112, 50], [170, 168, 160]], np.float32)
"""Grass, asphalt, dirt, dark grass, paving (RGB)."""
LANDMARKS = {
    "tree": ([40, 110, 40], 1.6, 0.5),
    "hydrant": ([200, 30, 30], 0.5, 0.18),
    "bench": ([110, 70, 35], 0.45, 0.7),
}
"""Name -> (colour, height in cells, width in cells)."""
_HEADING = np.array([(-1, 0), (0, 1), (1, 0), (0, -1)])  # (drow, dcol) for N, E, S, W


@dataclass(frozen=True)
class ImageConfig:
    """Image size and scene dressing.

    Attributes:
        width, height: Pixels (96×32 by default).
        landmark_rate: Probability that a cell holds a landmark.
        jitter: Std of per-state brightness noise.
        view_depth: Cells visible ahead.
    """

    width: int = 96
    height: int = 32
    landmark_rate: float = 0.08
    jitter: float = 0.06
    view_depth: int = 8


class GridImages:
    """Renders and caches the image of every state of a grid world.

    Args:
        world: The grid world.
        seed: Seeds terrain, landmarks and lighting (same seed, same pictures).
        config: Sizes.
    """

    def __init__(self, world: GridWorld, seed: int = 0, config: ImageConfig | None = None) -> None:
        self.world, self.cfg = world, config or ImageConfig()
        rng = np.random.default_rng([seed, 0x51F])
        rmax, cmax = int(world.cells[:, 0].max()) + 1, int(world.cells[:, 1].max()) + 1
        blobs = rng.integers(0, len(TERRAINS), size=(rmax // 4 + 2, cmax // 4 + 2))
        self.terrain = np.full((rmax, cmax), -1, np.int64)
        r, c = world.cells[:, 0], world.cells[:, 1]
        self.terrain[r, c] = blobs[r // 4, c // 4]
        self.landmark = np.full((rmax, cmax), -1, np.int64)
        has = rng.random(len(r)) < self.cfg.landmark_rate
        self.landmark[r[has], c[has]] = rng.integers(0, len(LANDMARKS), int(has.sum()))
        self.sun = rng.uniform(0.8, 1.15, size=world.num_states)
        self.tint = rng.normal(0.0, self.cfg.jitter, size=(world.num_states, 3))
        self._cache: dict[int, U8] = {}

    def __call__(self, state: int) -> U8:
        """The ``(height, width, 3)`` uint8 image of ``state`` (cached)."""
        image = self._cache.get(state)
        if image is None:
            image = self._cache[state] = self._render(state)
            image.setflags(write=False)
        return image

    def all(self) -> U8:
        """Every state's image, ``(num_states, height, width, 3)``."""
        return np.stack([self(s) for s in range(self.world.num_states)])

    def _render(self, state: int) -> U8:
        h, w = self.cfg.height, self.cfg.width
        row, col = self.world.cell_of(state)
        heading = self.world.heading_of(state)
        fwd, right = _HEADING[heading], _HEADING[(heading + 1) % 4]
        img = np.zeros((h, w, 3), np.float32)
        horizon = h // 2
        sky = np.linspace(1.0, 0.7, horizon)[:, None] * np.array([120, 170, 230], np.float32)
        img[:horizon] = sky[:, None, :] * self.sun[state]
        ys = np.arange(horizon, h)
        depth = (h - horizon) / np.maximum(ys - horizon + 0.5, 0.5) * 0.9  # cells ahead per pixel row
        xs = (np.arange(w) - w / 2) / (w / 2)  # -1 .. 1
        lateral = xs[None, :] * depth[:, None] * 0.9
        fr = np.rint(depth[:, None]).astype(np.int64) * fwd[0] + np.rint(lateral).astype(np.int64) * right[0] + row
        fc = np.rint(depth[:, None]).astype(np.int64) * fwd[1] + np.rint(lateral).astype(np.int64) * right[1] + col
        inside = (fr >= 0) & (fr < self.terrain.shape[0]) & (fc >= 0) & (fc < self.terrain.shape[1])
        kind = np.full(fr.shape, -1)
        kind[inside] = self.terrain[fr[inside], fc[inside]]
        ground = np.where(kind[..., None] >= 0, TERRAINS[np.maximum(kind, 0)], np.array([60, 60, 64], np.float32))
        texture = 1.0 + 0.08 * np.sin(fr * 2.1 + fc * 1.3)[..., None]
        img[horizon:] = ground * texture * self.sun[state]
        self._draw_landmarks(img, row, col, fwd, right, horizon)
        img *= 1.0 + self.tint[state]
        return np.clip(img, 0, 255).astype(np.uint8)

    def _draw_landmarks(self, img: NDArray[np.float32], row: int, col: int, fwd: NDArray[np.int64],
                        right: NDArray[np.int64], horizon: int) -> None:  # fmt: skip
        h, w = img.shape[:2]
        names = list(LANDMARKS)
        for d in range(self.cfg.view_depth, 0, -1):  # far to near, so near ones cover far ones
            for lat in range(-d, d + 1):
                r, c = row + d * fwd[0] + lat * right[0], col + d * fwd[1] + lat * right[1]
                if not (0 <= r < self.landmark.shape[0] and 0 <= c < self.landmark.shape[1]) or self.landmark[r, c] < 0:
                    continue
                colour, height, width = LANDMARKS[names[int(self.landmark[r, c])]]
                x = int(w / 2 + lat / d * w / 2 / 0.9)
                half = max(1, int(width / d * w / 4))
                top = max(0, int(horizon - height / d * h / 2))
                bottom = min(h, int(horizon + (h - horizon) / (d + 0.5)))
                if x + half < 0 or x - half >= w:
                    continue
                img[top:bottom, max(0, x - half) : min(w, x + half)] = np.array(colour, np.float32)


class RegionImages:
    """The images of a region's states: its parent world's renders (a region looks like its part of the world).

    Args:
        region: A :class:`~kgnav.graph.grid.SubWorld`.
        seed, config: As :class:`GridImages`, for the parent world.
    """

    def __init__(self, region: SubWorld, seed: int = 0, config: ImageConfig | None = None) -> None:
        self.world, self.parent = region, GridImages(region.parent, seed, config)
        self.cfg = self.parent.cfg

    def __call__(self, state: int) -> U8:
        """The image of region state ``state``."""
        return self.parent(int(self.world.parent_state[state]))

    def all(self) -> U8:
        """Every region state's image, ``(num_states, height, width, 3)``."""
        return np.stack([self(s) for s in range(self.world.num_states)])


def images_for(world: GridWorld, seed: int = 0, config: ImageConfig | None = None) -> GridImages | RegionImages:
    """The renderer of a world, or of a region (sharing its parent's images)."""
    return RegionImages(world, seed, config) if isinstance(world, SubWorld) else GridImages(world, seed, config)
