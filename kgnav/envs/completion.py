"""Training and test data for semantic map completion (HSPNav Sec. III-B's SMCN), and its two baselines.

A sample is a pose in an objectnav house with

- the **input**: the 128 × 128 egocentric local map of what the camera saw over the last ``memory`` (5)
  frames — per cell the category of the pixel that landed there (ground-truth segmentation, the "+GT"
  setting), :data:`UNKNOWN` where no pixel did;
- the **target**: the house's true category of every cell of that crop, :data:`IGNORE` outside the house.

Poses come from short random walks (forward 0.25 m or a 30° turn, real collisions) from random free
cells, so a crop's observed part looks like a moving robot's: a cone ahead, the recent past behind.

The houses hold ~180 object classes, more than HSPNav's K = 40 map channels; :class:`CompletionCategories`
keeps floor, wall, the 7 goal categories (their classes merged, as :data:`~kgnav.envs.objectnav.GOAL_CLASSES`
does), the next most frequent classes of the training houses, and "other object" for the rest: K = 40.

Baselines: :func:`fill_unknown` with ``"floor"`` (the observed map as it is, the unknown read as the
majority class) and ``"nearest"`` (each unknown cell takes the label of the nearest observed cell).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.ndimage as ndi
from numpy.typing import NDArray
from tqdm.auto import tqdm

from kgnav.errors import ConfigError
from kgnav.goals import GOAL_CLASSES, GOALS
from kgnav.graph.semantic_map import LOCAL_MAP, Camera, SemanticMap, egocentric_cells

from .camera import Raycaster
from .objectnav_tasks import ObjectNavTasks

__all__ = ["IGNORE", "MEMORY", "CompletionCategories", "completion_samples", "fill_unknown"]

IGNORE = 255
"""Target value of cells outside the house (no truth to complete)."""
MEMORY = 5
"""Frames a sample's input remembers (the issue's "what the camera saw over the last 5 frames")."""
K = 40
"""HSPNav Sec. IV-A: 40 categories."""
U8 = NDArray[np.uint8]


@dataclass(frozen=True)
class CompletionCategories:
    """The K map categories and which house classes each one holds; see the module docstring.

    Attributes:
        names: Category names, ``names[k]`` for id ``k`` (0 floor, 1 wall).
        members: Per category, the house classes it holds (floor and wall: none; "other object": the rest).
    """

    names: tuple[str, ...]
    members: tuple[tuple[str, ...], ...]

    @property
    def unknown(self) -> int:
        """The input's "unknown" id: K."""
        return len(self.names)

    @classmethod
    def from_houses(cls, tasks: ObjectNavTasks, houses: Sequence[int], k: int = K) -> CompletionCategories:
        """Floor, wall, the goal categories, the most frequent other classes of ``houses``, "other object"."""
        goal_members = {c for g in GOALS for c in GOAL_CLASSES[g]}
        counts: Counter[str] = Counter()
        for h in houses:
            scene, _ = tasks.house(h)
            counts.update(o.name for o in scene.objects if o.name not in goal_members)
        room = k - 3 - len(GOALS)
        if room < 0:
            raise ConfigError("k", k, fix=f"at least {3 + len(GOALS)} categories (floor, wall, goals, other)")
        frequent = [name for name, _ in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:room]]
        return cls.from_names(("floor", "wall", *GOALS, *frequent, "other object"), tasks.classes)

    @classmethod
    def from_names(cls, names: Sequence[str], classes: Sequence[str]) -> CompletionCategories:
        """The categories of saved ``names`` over a house vocabulary ``classes`` (what a checkpoint keeps).

        Floor and wall hold no class, a goal category its :data:`~kgnav.envs.objectnav.GOAL_CLASSES`, the last
        ("other object") every class no other category holds, any other name itself.
        """
        if len(names) < 3 or tuple(names[:2]) != ("floor", "wall") or names[-1] != "other object":
            raise ConfigError("categories", list(names)[:3], fix="floor, wall, ..., other object (a saved list)")
        inner = [GOAL_CLASSES.get(n, (n,)) for n in names[2:-1]]
        taken = {c for members in inner for c in members}
        rest = tuple(sorted(c for c in classes if c not in taken))
        return cls(tuple(names), ((), (), *inner, rest))

    def lookup(self, classes: Sequence[str]) -> U8:
        """Raster label id → category id (``0`` floor, ``1`` wall, ``2 + i`` the i-th of ``classes``)."""
        index = {c: k for k, members in enumerate(self.members) for c in members}
        other = len(self.names) - 1
        out = np.array([0, 1, *(index.get(c, other) for c in classes)], np.uint8)
        return out


def completion_samples(
    tasks: ObjectNavTasks,
    houses: Sequence[int],
    categories: CompletionCategories,
    *,
    walks: int = 5,
    steps: int = 24,
    memory: int = MEMORY,
    size: int = LOCAL_MAP,
    seed: int = 0,
    camera: Camera | None = None,
    quiet: bool = True,
) -> tuple[U8, U8]:
    """``(inputs, targets)``, each ``(N, size, size)`` uint8, N = houses × walks × (steps − memory + 1).

    Deterministic for a seed; see the module docstring.
    """
    if walks < 1 or steps < memory or memory < 1:
        raise ConfigError("steps", steps, fix="walks >= 1 and steps >= memory >= 1")
    cam = camera or Camera()
    cast = Raycaster(cam)
    per_walk = steps - memory + 1
    n = len(houses) * walks * per_walk
    inputs = np.full((n, size, size), categories.unknown, np.uint8)
    targets = np.full((n, size, size), IGNORE, np.uint8)
    k = 0
    for h in tqdm(houses, desc="completion samples", unit="house", disable=quiet):
        _, hr = tasks.house(h)
        r = hr.raster
        lookup = categories.lookup(hr.classes)
        truth = np.where(hr.void, IGNORE, lookup[np.clip(r.label, 0, None)]).astype(np.uint8)
        grid = SemanticMap(r.height.shape, r.origin, r.resolution, classes=categories.unknown, camera=cam)
        rng = np.random.default_rng([seed, h, 0x534D43])
        free = np.argwhere(hr.free)
        seen_at = np.full(r.height.shape[0] * r.height.shape[1], -(10**9), np.int64)
        label_at = np.zeros(seen_at.size, np.uint8)
        for _ in range(walks):
            row, col = free[int(rng.integers(len(free)))]
            pose = (
                r.origin[0] + (col + 0.5) * r.resolution,
                r.origin[1] + (row + 0.5) * r.resolution,
                float(rng.uniform(-math.pi, math.pi)),
            )
            seen_at[:] = -(10**9)
            for t in range(steps):
                depth, semantic = cast(r, pose)
                flat, ok = grid.cells(depth, pose)
                cells = flat[ok]
                seen_at[cells] = t
                label_at[cells] = lookup[np.clip(semantic[ok], 0, None)]
                if t >= memory - 1:
                    rr, cc, inside = egocentric_cells(pose, size, r.origin, r.resolution, r.height.shape)
                    at = rr * r.height.shape[1] + cc
                    observed = inside & (seen_at[at] > t - memory)
                    inputs[k][observed] = label_at[at][observed]
                    targets[k][inside] = truth[rr, cc][inside]
                    k += 1
                pose = _walk(rng, hr.free, r.origin, r.resolution, pose)
    return inputs, targets


def _walk(
    rng: np.random.Generator,
    free: NDArray[np.bool_],
    origin: tuple[float, float],
    res: float,
    pose: tuple[float, float, float],
) -> tuple[float, float, float]:
    """One random-walk action: forward 0.25 m (70 %) unless blocked, else a 30° turn either way."""
    x, y, theta = pose
    if rng.random() < 0.7:
        ok = True
        for s in (0.05, 0.1, 0.15, 0.2, 0.25):
            row, col = (
                int((y + s * math.sin(theta) - origin[1]) // res),
                int((x + s * math.cos(theta) - origin[0]) // res),
            )
            if not (0 <= row < free.shape[0] and 0 <= col < free.shape[1] and free[row, col]):
                ok = False
                break
        if ok:
            return x + 0.25 * math.cos(theta), y + 0.25 * math.sin(theta), theta
    return x, y, theta + math.radians(30.0) * (1 if rng.random() < 0.5 else -1)


def fill_unknown(inputs: U8, unknown: int, how: str = "nearest", floor: int = 0) -> U8:
    """A baseline completion: each ``unknown`` cell gets ``floor`` or the label of the nearest known cell."""
    if how not in ("nearest", "floor"):
        raise ConfigError("how", how, fix="'nearest' or 'floor'")
    out = inputs.copy()
    for k in range(len(out)):
        missing = out[k] == unknown
        if not missing.any():
            continue
        if how == "floor" or missing.all():
            out[k][missing] = floor
            continue
        _, (ri, ci) = ndi.distance_transform_edt(missing, return_indices=True)
        out[k] = out[k][ri, ci]
    return out
