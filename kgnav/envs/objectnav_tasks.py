"""ObjectNav episodes: the test houses' episodes and the goal mix of the training ones."""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kgnav.envs.house import HouseGenerator
from kgnav.envs.house_raster import HouseRaster, geodesic, house_raster
from kgnav.envs.scene import Scene
from kgnav.errors import ConfigError, NodeNotFound
from kgnav.goals import GOAL_CLASSES, GOALS, PAPER_GOAL_COUNTS

__all__ = ["ObjectNavEpisode", "ObjectNavTasks", "goal_mix"]


@dataclass
class ObjectNavEpisode:
    """One episode: the house, the goal category, the start pose, the geodesic field to the goal region."""

    house: int
    goal: int
    start: tuple[float, float, float]
    field: NDArray[np.float32]
    target: NDArray[np.bool_]  # cells of the goal's instances
    shortest: float


class ObjectNavTasks:
    """ObjectNav episodes on procedural houses (deterministic for a seed).

    Args:
        seed: Seed of houses and episodes.
        episodes: Episodes in the set.
        per_house: Episodes per house.
        generator: House generator (the shipped knowledge by default).
        goals: The goal category of each episode (e.g. :func:`goal_mix`); a house that lacks an episode's
            category gives way to a fresh one (counted in ``skipped``). ``None``: a category the house holds,
            drawn uniformly.
    """

    def __init__(
        self,
        seed: int = 0,
        episodes: int = 100,
        per_house: int = 10,
        generator: HouseGenerator | None = None,
        goals: Sequence[str] | None = None,
    ) -> None:
        if episodes < 1 or per_house < 1:
            raise ConfigError("episodes", episodes, fix="at least one episode and one per house")
        if goals is not None:
            unknown = sorted(set(goals) - set(GOALS))
            if unknown or len(goals) != episodes:
                raise ConfigError(
                    "goals", unknown or len(goals), fix=f"one of {', '.join(GOALS)} per episode ({episodes})"
                )
        self.goals = None if goals is None else tuple(GOALS.index(g) for g in goals)
        self.seed, self.n, self.per_house = seed, episodes, per_house
        self.generator = generator or HouseGenerator()
        self.classes = tuple(sorted(set(self.generator.priors.objects)))
        self.skipped = 0
        self._houses: OrderedDict[int, tuple[Scene, HouseRaster]] = OrderedDict()
        self._fields: OrderedDict[tuple[int, int], NDArray[np.float32]] = OrderedDict()

    def __len__(self) -> int:
        return self.n

    def house(self, h: int) -> tuple[Scene, HouseRaster]:
        """House ``h`` and its raster (the last few cached)."""
        if h not in self._houses:
            scene = self.generator.generate(seed=self.seed * 1_000_003 + 700_000 + h, scan=f"objnav{self.seed}-{h}")
            self._houses[h] = (scene, house_raster(scene, classes=self.classes))
            if len(self._houses) > 8:
                self._houses.popitem(last=False)
        self._houses.move_to_end(h)
        return self._houses[h]

    def get(self, i: int) -> tuple[Scene, HouseRaster, ObjectNavEpisode]:
        """Episode ``i``: a goal category the house holds, and a start from which it is reachable."""
        if not 0 <= i < self.n:
            raise ConfigError("episode", i, fix=f"an index in [0, {self.n})")
        for attempt in range(20):  # a house without a reachable goal is skipped (counted) for a fresh one
            h = i // self.per_house + 10_000 * attempt
            scene, hr = self.house(h)
            rng = np.random.default_rng([self.seed, h, i % self.per_house, 0x0B7])
            present = [g for g in range(len(GOALS)) if self._target(hr, g).any()]
            if self.goals is not None:
                present = [g for g in present if g == self.goals[i]]
            for _ in range(5 if present else 0):
                g = int(rng.choice(present))
                target = self._target(hr, g)
                field = self.field(h, g)
                rows, cols = np.nonzero(hr.free & np.isfinite(field) & (field > 1.0))
                if rows.size:
                    k = int(rng.integers(rows.size))
                    r = hr.raster
                    x = r.origin[0] + (cols[k] + 0.5) * r.resolution
                    y = r.origin[1] + (rows[k] + 0.5) * r.resolution
                    start = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
                    return scene, hr, ObjectNavEpisode(h, g, start, field, target, float(field[rows[k], cols[k]]))
            self.skipped += 1
        raise NodeNotFound(f"episode {i}", where="houses with a reachable goal category", fix="use another seed")

    def field(self, h: int, goal: int) -> NDArray[np.float32]:
        """The geodesic distance field of house ``h`` to goal category ``goal``'s success region (the last 32 cached).

        Episodes of one house share it, so a field is computed once per (house, category), not per episode.
        """
        key = (h, goal)
        if key not in self._fields:
            _, hr = self.house(h)
            self._fields[key] = geodesic(
                hr.free, self._target(hr, goal), hr.raster.resolution, walls=hr.raster.label == 1
            )
            if len(self._fields) > 32:
                self._fields.popitem(last=False)
        self._fields.move_to_end(key)
        return self._fields[key]

    def _target(self, hr: HouseRaster, goal: int) -> NDArray[np.bool_]:
        ids = [2 + hr.classes.index(c) for c in GOAL_CLASSES[GOALS[goal]] if c in hr.classes]
        out: NDArray[np.bool_] = np.isin(hr.raster.label, ids)
        return out


def goal_mix(episodes: int, counts: dict[str, int] | None = None, seed: int = 0) -> list[str]:
    """``episodes`` goal categories in the proportions of ``counts`` (default :data:`PAPER_GOAL_COUNTS`), shuffled.

    Each category gets its share rounded down, and the largest remainders one more, so 687 episodes give the
    paper's counts exactly; the order is a seeded shuffle (any prefix keeps roughly the mix).
    """
    counts = counts or PAPER_GOAL_COUNTS
    if episodes < 1 or not counts or min(counts.values()) < 0 or sum(counts.values()) < 1:
        raise ConfigError("goal counts", counts, fix="at least one episode and non-negative counts")
    total = sum(counts.values())
    names = sorted(counts)
    share = np.array([counts[n] * episodes / total for n in names])
    take = np.floor(share).astype(int)
    for k in np.argsort(-(share - take), kind="stable")[: episodes - int(take.sum())]:
        take[k] += 1
    out = [n for n, t in zip(names, take, strict=True) for _ in range(int(t))]
    order = np.random.default_rng([seed, 0x6D6978]).permutation(len(out))
    return [out[k] for k in order]
