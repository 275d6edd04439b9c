"""Procedural first-person images of grid-world states: terrain, landmarks in perspective, lighting.

SF-ODNav observes 1280×480 camera frames (resized to 256×96) recorded per (cell, heading). With no
camera here, each state gets a rendered view instead: the cells ahead drawn in perspective with
their terrain textures, landmarks (hydrants, trees, benches) scaled by depth, a distant skyline
(buildings and tree lines around the area, seen with parallax: where they stand in the view tells
roughly where the camera is, as it does outdoors) and a sky — small enough (default 96×32) to train on CPU.

Places can be told apart, as in the paper's street images: the ground cover of every district has its own
colours (a seeded field that varies smoothly over the area at two scales, :func:`district_field`), so
views from nearby states look alike and views from far apart do not. ``benchmarks/bench_grid.py`` measures
it: the share of each state's 10 nearest raw-pixel neighbours that lie within 3 cells is 0.89 on
environment 1 (0.43 before the districts, with 14 distant buildings instead of 60, twice the landmarks
and per-state lighting noise; chance 0.07).

Appearances change the pixels but not the place: a variant relights the view, shifts its colour balance
and moves the camera (a lateral offset and a yaw). Appearance seed 0 keeps variant 0 as the base view (the
training renders); every other appearance seed draws all its variants, so held-out renders never show a
training image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError
from kgnav.graph.grid import GridWorld, SubWorld

U8 = NDArray[np.uint8]
TERRAINS = np.array([[86, 140, 62], [120, 120, 118], [150, 122, 84], [70, 112, 50], [170, 168, 160]], np.float32)
"""Grassland palette: grass, asphalt, dirt, dark grass, paving (RGB)."""
FOREST = np.array([[46, 84, 38], [92, 74, 52], [62, 98, 44], [34, 60, 30], [110, 96, 70]], np.float32)
"""Forest palette: moss, leaf litter, undergrowth, deep shade, forest track (RGB)."""
PALETTES = {"grassland": TERRAINS, "forest": FOREST}
FOREST_COLUMNS = {"env2": (1, 16), "env2-842": (1, 16)}
"""SF-ODNav Sec. IV-D: environment 2's columns 1-16 are the forest area (E2), 17-27 grassland (E3);
environment 1 is grassland (E1)."""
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
        landmark_rate: Probability that a cell holds a landmark (three times as likely in forest cells,
            and mostly trees there).
        district: Strength of the districts' colours: the colour of a cell's ground cover and landmark is
            its terrain's (or landmark's) times ``1 + tanh(district × field) / 2`` per channel, within
            half and one and a half of it (0: every district alike).
        district_scales: Length scales of the district field, in cells (a fine and a coarse one).
        jitter: Std of a variant's colour balance.
        view_depth: Cells visible ahead.
        skyline: Distant buildings and tree lines around the area (0: none).
        variants: Renders per state: variant 0 is the state's base view; the others change the lighting,
            the colour balance and the camera (a lateral offset and a yaw), drawn from the appearance seed.
        offset: Largest lateral camera offset of a variant, in cells.
        yaw: Largest camera yaw of a variant, in degrees.
        light: Largest relative change of the lighting of a variant.
    """

    width: int = 96
    height: int = 32
    landmark_rate: float = 0.04
    district: float = 2.0
    district_scales: tuple[float, ...] = (5.0, 15.0)
    jitter: float = 0.06
    view_depth: int = 8
    variants: int = 1
    skyline: int = 60
    offset: float = 0.3
    yaw: float = 8.0
    light: float = 0.25

    def __post_init__(self) -> None:
        if self.skyline < 0:
            raise ConfigError("skyline", self.skyline, fix="0 or more distant buildings")
        for name in ("width", "height", "view_depth", "variants"):
            if getattr(self, name) < 1:
                raise ConfigError(name, getattr(self, name), fix="a positive number")
        if not self.district_scales or min(self.district_scales) <= 0:
            raise ConfigError("district_scales", self.district_scales, fix="one or more positive lengths in cells")
        for name in ("landmark_rate", "district", "jitter", "offset", "yaw", "light"):
            if getattr(self, name) < 0:
                raise ConfigError(name, getattr(self, name), fix="0 or more")


class GridImages:
    """Renders and caches the images of every state of a grid world, in ``config.variants`` appearances.

    Args:
        world: The grid world.
        seed: The layout seed: terrain, landmarks and each state's base lighting (same seed, same world).
        config: Sizes and appearance variation.
        appearance_seed: Seeds the variants' lighting, colour balance and camera; evaluating on another
            appearance seed shows the same world under appearances never trained on.
    """

    def __init__(
        self, world: GridWorld, seed: int = 0, config: ImageConfig | None = None, appearance_seed: int = 0
    ) -> None:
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
        field = district_field((rmax, cmax), self.cfg.district_scales, np.random.default_rng([seed, 0xD15]))
        self.district = 1.0 + 0.5 * np.tanh(self.cfg.district * field)  # colour factors in (0.5, 1.5)
        self.forest = np.zeros((rmax, cmax), bool)  # cells of the forest palette
        first_last = FOREST_COLUMNS.get(world.name)
        if first_last is not None:
            self.forest[:, first_last[0] - 1 : first_last[1]] = True
            trees = self.forest[r, c] & (rng.random(len(r)) < 2 * self.cfg.landmark_rate)  # denser, and trees
            self.landmark[r[trees], c[trees]] = list(LANDMARKS).index("tree")
        # the skyline: buildings and tree lines on a ring 1.2-2x the area's extent from its middle
        middle, extent = np.array([rmax, cmax]) / 2.0, max(rmax, cmax) / 2.0
        sky = np.random.default_rng([seed, 0x5C1])
        k = self.cfg.skyline
        angle = np.sort(sky.uniform(0, 2 * np.pi, k))
        far = extent * sky.uniform(1.2, 2.0, k)
        self.towers = np.column_stack(
            [
                middle[0] + far * np.sin(angle),
                middle[1] + far * np.cos(angle),
                sky.uniform(4.0, 14.0, k),
                sky.uniform(2.0, 6.0, k),
            ]
        )  # row, col, height, width
        self.tower_colour = sky.uniform(40, 200, (k, 3)).astype(np.float32)
        v, n = self.cfg.variants, world.num_states
        look = np.random.default_rng([appearance_seed, 0xA77])
        self.light = np.ones((v, n))
        self.balance = np.zeros((v, n, 3))
        self.camera = np.zeros((v, n, 2))  # lateral offset (cells), yaw (fraction of the half-width)
        first = 1 if appearance_seed == 0 else 0  # seed 0 keeps the base view as variant 0
        drawn = v - first
        if drawn > 0:
            self.light[first:] = 1.0 + look.uniform(-self.cfg.light, self.cfg.light, size=(drawn, n))
            self.balance[first:] = look.normal(0.0, self.cfg.jitter, size=(drawn, n, 3))
            self.camera[first:, :, 0] = look.uniform(-self.cfg.offset, self.cfg.offset, size=(drawn, n))
            self.camera[first:, :, 1] = look.uniform(-self.cfg.yaw, self.cfg.yaw, size=(drawn, n)) / 45.0  # 90° HFOV
        self._cache: dict[tuple[int, int], U8] = {}

    def __call__(self, state: int, variant: int = 0) -> U8:
        """The ``(height, width, 3)`` uint8 image of ``state`` in appearance ``variant`` (cached)."""
        key = (state, variant)
        image = self._cache.get(key)
        if image is None:
            if not 0 <= variant < self.cfg.variants:
                raise ConfigError("variant", variant, fix=f"a variant in 0..{self.cfg.variants - 1}")
            image = self._cache[key] = self._render(state, variant)
            image.setflags(write=False)
        return image

    def all(self, variant: int = 0) -> U8:
        """Every state's image in one appearance, ``(num_states, height, width, 3)``."""
        return np.stack([self(s, variant) for s in range(self.world.num_states)])

    def every_variant(self) -> U8:
        """Every state in every appearance, ``(variants, num_states, height, width, 3)``."""
        return np.stack([self.all(v) for v in range(self.cfg.variants)])

    def _render(self, state: int, variant: int = 0) -> U8:
        h, w = self.cfg.height, self.cfg.width
        row, col = self.world.cell_of(state)
        heading = self.world.heading_of(state)
        fwd, right = _HEADING[heading], _HEADING[(heading + 1) % 4]
        img = np.zeros((h, w, 3), np.float32)
        horizon = h // 2
        offset, yaw = self.camera[variant, state]
        sun = self.light[variant, state]
        sky = np.linspace(1.0, 0.7, horizon)[:, None] * np.array([120, 170, 230], np.float32)
        img[:horizon] = sky[:, None, :] * sun
        self._draw_skyline(img, row, col, fwd, right, horizon, offset, yaw)
        ys = np.arange(horizon, h)
        depth = (h - horizon) / np.maximum(ys - horizon + 0.5, 0.5) * 0.9  # cells ahead per pixel row
        xs = (np.arange(w) - w / 2) / (w / 2) + yaw  # -1 .. 1, turned by the camera's yaw
        lateral = xs[None, :] * depth[:, None] * 0.9 + offset
        fr = np.rint(depth[:, None]).astype(np.int64) * fwd[0] + np.rint(lateral).astype(np.int64) * right[0] + row
        fc = np.rint(depth[:, None]).astype(np.int64) * fwd[1] + np.rint(lateral).astype(np.int64) * right[1] + col
        inside = (fr >= 0) & (fr < self.terrain.shape[0]) & (fc >= 0) & (fc < self.terrain.shape[1])
        kind = np.full(fr.shape, -1)
        kind[inside] = self.terrain[fr[inside], fc[inside]]
        forest = np.zeros(fr.shape, bool)
        forest[inside] = self.forest[fr[inside], fc[inside]]
        colours = np.where(forest[..., None], FOREST[np.maximum(kind, 0)], TERRAINS[np.maximum(kind, 0)])
        colours = colours * self.district[np.where(inside, fr, 0), np.where(inside, fc, 0)]
        ground = np.where(kind[..., None] >= 0, colours, np.array([60, 60, 64], np.float32))
        texture = 1.0 + 0.08 * np.sin(fr * 2.1 + fc * 1.3)[..., None]
        img[horizon:] = ground * texture * sun
        self._draw_landmarks(img, row, col, fwd, right, horizon, offset, yaw)
        img *= 1.0 + self.balance[variant, state]
        return np.clip(img, 0, 255).astype(np.uint8)

    def _draw_skyline(
        self,
        img: NDArray[np.float32],
        row: int,
        col: int,
        fwd: NDArray[np.int64],
        right: NDArray[np.int64],
        horizon: int,
        offset: float,
        yaw: float,
    ) -> None:
        """Distant buildings above the horizon, far ones first, placed by their bearing (parallax)."""
        h, w = img.shape[:2]
        rel = self.towers[:, :2] - np.array([row, col], np.float64)
        ahead, lateral = rel @ fwd, rel @ right - offset
        for t in np.argsort(-np.hypot(ahead, lateral)):
            if ahead[t] <= 0.5:
                continue
            x = int(w / 2 + (lateral[t] / ahead[t] / 0.9 - yaw) * w / 2)
            half = max(1, int(self.towers[t, 3] / ahead[t] * w / 4))
            top = max(0, int(horizon - self.towers[t, 2] / ahead[t] * h))
            if x + half < 0 or x - half >= w or top >= horizon:
                continue
            img[top:horizon, max(0, x - half) : min(w, x + half)] = self.tower_colour[t]

    def _draw_landmarks(
        self,
        img: NDArray[np.float32],
        row: int,
        col: int,
        fwd: NDArray[np.int64],
        right: NDArray[np.int64],
        horizon: int,
        offset: float = 0.0,
        yaw: float = 0.0,
    ) -> None:
        h, w = img.shape[:2]
        names = list(LANDMARKS)
        for d in range(self.cfg.view_depth, 0, -1):  # far to near, so near ones cover far ones
            for lat in range(-d, d + 1):
                r, c = row + d * fwd[0] + lat * right[0], col + d * fwd[1] + lat * right[1]
                if not (0 <= r < self.landmark.shape[0] and 0 <= c < self.landmark.shape[1]) or self.landmark[r, c] < 0:
                    continue
                colour, height, width = LANDMARKS[names[int(self.landmark[r, c])]]
                x = int(w / 2 + ((lat - offset) / d / 0.9 - yaw) * w / 2)
                half = max(1, int(width / d * w / 4))
                top = max(0, int(horizon - height / d * h / 2))
                bottom = min(h, int(horizon + (h - horizon) / (d + 0.5)))
                if x + half < 0 or x - half >= w:
                    continue
                paint = np.array(colour, np.float32) * self.district[r, c]
                img[top:bottom, max(0, x - half) : min(w, x + half)] = paint


def district_field(shape: tuple[int, int], scales: tuple[float, ...], rng: np.random.Generator) -> NDArray[np.float64]:
    """A smooth random colour field over a ``(rows, cols)`` area, ``(rows, cols, 3)``, unit std overall.

    At each length scale ℓ, about 1.5 Gaussian bumps of width ℓ per ℓ × ℓ cells, each with a random RGB
    weight; the scales add with equal weight. Its correlation falls smoothly with distance, so nearby
    cells share colours and far ones do not.
    """
    rr, cc = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    out = np.zeros((*shape, 3))
    for scale in scales:
        layer = np.zeros((*shape, 3))
        for _ in range(max(4, int(1.5 * shape[0] * shape[1] / scale**2))):
            r0, c0, width = rng.uniform(0, shape[0]), rng.uniform(0, shape[1]), scale * rng.uniform(0.7, 1.4)
            bump = np.exp(-((rr - r0) ** 2 + (cc - c0) ** 2) / (2 * width**2))
            layer += bump[..., None] * rng.normal(0.0, 1.0, 3)
        out += layer / max(float(layer.std()), 1e-9)
    return out / max(float(out.std()), 1e-9)


class RegionImages:
    """The images of a region's states: its parent world's renders (a region looks like its part of the world).

    Args:
        region: A :class:`~kgnav.graph.grid.SubWorld`.
        seed: As :class:`GridImages`, for the parent world.
        config: As :class:`GridImages`, for the parent world.
    """

    def __init__(
        self, region: SubWorld, seed: int = 0, config: ImageConfig | None = None, appearance_seed: int = 0
    ) -> None:
        self.world, self.parent = region, GridImages(region.parent, seed, config, appearance_seed)
        self.cfg = self.parent.cfg

    def __call__(self, state: int, variant: int = 0) -> U8:
        """The image of region state ``state`` in appearance ``variant``."""
        return self.parent(int(self.world.parent_state[state]), variant)

    def all(self, variant: int = 0) -> U8:
        """Every region state's image in one appearance, ``(num_states, height, width, 3)``."""
        return np.stack([self(s, variant) for s in range(self.world.num_states)])

    def every_variant(self) -> U8:
        """Every region state in every appearance, ``(variants, num_states, height, width, 3)``."""
        return np.stack([self.all(v) for v in range(self.cfg.variants)])


def images_for(
    world: GridWorld, seed: int = 0, config: ImageConfig | None = None, appearance_seed: int = 0
) -> GridImages | RegionImages:
    """The renderer of a world, or of a region (sharing its parent's images)."""
    if isinstance(world, SubWorld):
        return RegionImages(world, seed, config, appearance_seed)
    return GridImages(world, seed, config, appearance_seed)
