"""Comparisons between variants that a reader can trust: paired by seed, intervals over seeds first.

A learned system's result varies more from one training seed to the next than from one evaluation episode
to the next; an interval that resamples episodes only (one trained network per variant, or seeds pooled)
answers "would these networks do better on other episodes", not "does this variant train better". So every
comparison here is made over **seeds**: variant A's and variant B's runs with the same seed form a pair, the
seed-level differences of their means give the estimate and its 95 % interval (Student's t over seeds, or
a bootstrap over seeds), and the episode-level paired bootstrap (each draw resamples the same episodes for
both variants and every seed) is reported beside it as a second figure, never instead of it.

Examples:
    >>> d = paired_over_seeds({0: 0.42, 1: 0.40, 2: 0.47}, {0: 0.38, 1: 0.39, 2: 0.41})
    >>> round(d.mean, 3), d.n
    (0.037, 3)
    >>> d.low < d.mean < d.high
    True
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from kgnav.errors import ConfigError

__all__ = ["Difference", "episode_bootstrap", "paired_over_seeds", "seed_bootstrap"]


@dataclass(frozen=True)
class Difference:
    """A mean difference (A − B) with its interval.

    Attributes:
        mean: The estimate: the mean of the paired differences.
        low: The interval's lower end (``nan`` when it cannot be computed: one seed).
        high: Its upper end.
        n: How many pairs (seeds, or episodes for :func:`episode_bootstrap`).
        method: How the interval was made (``"t over seeds"``, ``"bootstrap over seeds"``,
            ``"paired bootstrap over episodes"``).
        p: Two-sided p-value of "no difference" (t-test on the seed differences; ``nan`` otherwise).
        level: The interval's coverage.
    """

    mean: float
    low: float
    high: float
    n: int
    method: str
    p: float = math.nan
    level: float = 0.95

    @property
    def excludes_zero(self) -> bool:
        """Whether the interval lies on one side of zero (a difference the seeds support)."""
        return bool(self.low > 0 or self.high < 0)

    def format(self, scale: float = 100.0, digits: int = 1) -> str:
        """``+3.7 [−1.2, +8.6]`` (in percentage points by default)."""
        if math.isnan(self.low):
            return f"{scale * self.mean:+.{digits}f} [n = {self.n}: no interval]"
        return f"{scale * self.mean:+.{digits}f} [{scale * self.low:+.{digits}f}, {scale * self.high:+.{digits}f}]"


def _pairs(a: Mapping[int, float], b: Mapping[int, float]) -> NDArray[np.float64]:
    """The differences A − B on the seeds both have (every seed must be in both)."""
    if set(a) != set(b):
        only = sorted(set(a) ^ set(b))
        raise ConfigError("seeds", only, fix="run both variants on the same seeds: a comparison is paired by seed")
    if not a:
        raise ConfigError("seeds", [], fix="at least one seed per variant")
    seeds = sorted(a)
    return np.array([float(a[s]) - float(b[s]) for s in seeds], dtype=np.float64)


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ConfigError("level", level, fix="a coverage in (0, 1), e.g. 0.95")


def paired_over_seeds(a: Mapping[int, float], b: Mapping[int, float], level: float = 0.95) -> Difference:
    """Mean of the seed-level differences A − B with Student's t interval over seeds.

    ``a`` and ``b`` map each seed to that run's mean metric (over the same evaluation episodes).

    Raises:
        ConfigError: If the variants were not run on the same seeds.
    """
    _check_level(level)
    d = _pairs(a, b)
    n, mean = len(d), float(d.mean())
    if n < 2:
        return Difference(mean, math.nan, math.nan, n, "t over seeds", level=level)
    from scipy import stats

    sd = float(d.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    exact = 1.0 if mean == 0.0 else 0.0  # every seed's difference the same: no spread to test against
    p = exact if sd == 0.0 else float(2 * stats.t.sf(abs(mean) / (sd / math.sqrt(n)), n - 1))
    return Difference(mean, mean - half, mean + half, n, "t over seeds", p=p, level=level)


def seed_bootstrap(
    a: Mapping[int, float], b: Mapping[int, float], level: float = 0.95, draws: int = 10_000, seed: int = 0
) -> Difference:
    """Mean of the seed-level differences A − B with a percentile bootstrap over seeds.

    With few seeds the bootstrap interval is too narrow (3 seeds have 10 distinct resamples): read it with
    :func:`paired_over_seeds` beside it.
    """
    _check_level(level)
    d = _pairs(a, b)
    n = len(d)
    if n < 2:
        return Difference(float(d.mean()), math.nan, math.nan, n, "bootstrap over seeds", level=level)
    rng = np.random.default_rng(seed)
    means = d[rng.integers(n, size=(draws, n))].mean(axis=1)
    low, high = np.quantile(means, [0.5 - level / 2, 0.5 + level / 2])
    return Difference(float(d.mean()), float(low), float(high), n, "bootstrap over seeds", level=level)


def episode_bootstrap(
    a: Sequence[ArrayLike] | ArrayLike,
    b: Sequence[ArrayLike] | ArrayLike,
    level: float = 0.95,
    draws: int = 10_000,
    seed: int = 0,
) -> Difference:
    """The paired bootstrap over episodes of mean(A) − mean(B), seeds averaged first.

    ``a`` and ``b`` are ``(seeds, episodes)`` per-episode values (or one row): every seed evaluated on the
    same episodes, in the same order, for both variants. Each draw resamples episode indices once and uses
    them for both variants and every seed, so the interval reflects episode sampling only — the second
    figure beside :func:`paired_over_seeds`.

    Raises:
        ConfigError: If the two arrays do not have the same shape (the same seeds and episodes).
    """
    _check_level(level)
    x, y = np.atleast_2d(np.asarray(a, dtype=np.float64)), np.atleast_2d(np.asarray(b, dtype=np.float64))
    if x.shape != y.shape or x.shape[1] == 0:
        raise ConfigError(
            "episodes", f"{x.shape} vs {y.shape}", fix="the same seeds and the same episodes for both variants"
        )
    per_episode = (x - y).mean(axis=0)  # the seed-mean difference on each episode
    n = len(per_episode)
    rng = np.random.default_rng(seed)
    means = per_episode[rng.integers(n, size=(draws, n))].mean(axis=1)
    low, high = np.quantile(means, [0.5 - level / 2, 0.5 + level / 2])
    return Difference(
        float(per_episode.mean()), float(low), float(high), n, "paired bootstrap over episodes", level=level
    )
