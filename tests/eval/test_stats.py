"""Seed-level paired comparisons: the interval is over seeds, the episode bootstrap only a second figure."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from kgnav.errors import ConfigError
from kgnav.eval.stats import episode_bootstrap, paired_over_seeds, seed_bootstrap


def test_the_t_interval_over_seeds_is_the_paired_t_test() -> None:
    a = {0: 0.52, 1: 0.47, 2: 0.55, 3: 0.50}
    b = {0: 0.49, 1: 0.46, 2: 0.50, 3: 0.51}
    d = paired_over_seeds(a, b)
    diffs = np.array([a[s] - b[s] for s in range(4)])
    half = stats.t.ppf(0.975, 3) * diffs.std(ddof=1) / 2
    assert d.mean == pytest.approx(diffs.mean()) and d.n == 4
    assert (d.low, d.high) == pytest.approx((diffs.mean() - half, diffs.mean() + half))
    assert d.p == pytest.approx(stats.ttest_rel(list(a.values()), list(b.values())).pvalue)


def test_seed_variance_that_episodes_cannot_see() -> None:
    """Three seeds whose networks differ a lot, evaluated on 2,000 episodes each: the episode bootstrap
    calls a difference that the seeds do not support."""
    rng = np.random.default_rng(1)
    seed_effect = {0: 0.08, 1: -0.05, 2: 0.02}  # training luck of each seed of variant A over B
    a = np.stack([rng.random(2000) < 0.40 + seed_effect[s] for s in range(3)]).astype(float)
    b = np.stack([rng.random(2000) < 0.40 for _ in range(3)]).astype(float)
    episodes = episode_bootstrap(a, b, draws=2000)
    seeds = paired_over_seeds({s: a[s].mean() for s in range(3)}, {s: b[s].mean() for s in range(3)})
    assert episodes.mean == pytest.approx(seeds.mean)
    assert episodes.excludes_zero and not seeds.excludes_zero
    assert seeds.high - seeds.low > 5 * (episodes.high - episodes.low)


def test_the_t_interval_covers_a_null_difference_at_its_level() -> None:
    rng = np.random.default_rng(0)
    covered = 0
    for _ in range(400):
        a = {s: float(v) for s, v in enumerate(rng.normal(0.5, 0.05, 5))}
        b = {s: float(v) for s, v in enumerate(rng.normal(0.5, 0.05, 5))}
        covered += not paired_over_seeds(a, b).excludes_zero
    assert 0.91 <= covered / 400 <= 0.99


def test_the_seed_bootstrap_agrees_with_t_on_many_seeds() -> None:
    rng = np.random.default_rng(3)
    a = {s: float(v) for s, v in enumerate(rng.normal(0.55, 0.04, 30))}
    b = {s: float(v) for s, v in enumerate(rng.normal(0.50, 0.04, 30))}
    t, boot = paired_over_seeds(a, b), seed_bootstrap(a, b, draws=4000)
    assert boot.mean == pytest.approx(t.mean)
    assert boot.low == pytest.approx(t.low, abs=0.01) and boot.high == pytest.approx(t.high, abs=0.01)


def test_unpaired_seeds_and_shapes_are_refused() -> None:
    with pytest.raises(ConfigError, match="same seeds"):
        paired_over_seeds({0: 0.1, 1: 0.2}, {0: 0.1, 2: 0.3})
    with pytest.raises(ConfigError, match="same seeds and the same episodes"):
        episode_bootstrap(np.zeros((2, 10)), np.zeros((3, 10)))
    with pytest.raises(ConfigError, match="coverage"):
        paired_over_seeds({0: 0.1}, {0: 0.2}, level=95)


def test_one_seed_has_an_estimate_and_no_interval() -> None:
    d = paired_over_seeds({7: 0.4}, {7: 0.3})
    assert d.mean == pytest.approx(0.1) and math.isnan(d.low) and not d.excludes_zero
    assert d.format() == "+10.0 [n = 1: no interval]"
    assert paired_over_seeds({0: 0.5, 1: 0.6}, {0: 0.4, 1: 0.45}).format().startswith("+12.5 [")
