"""SF-ODNav's training pairs: the paper's rule, how noisy it is on environment 1, and the checked variant."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs.grid_env import layout
from kgnav.errors import ConfigError
from kgnav.graph.grid_walks import pair_noise, random_walks, siamese_pairs


def test_the_pair_rule_is_noisy_and_the_checked_variant_drops_the_noise() -> None:
    world = layout("env1")
    walks = random_walks(world, seed=0)  # 200 steps from each of the 2,368 states
    assert walks.shape == (2368, 201)
    s1, s2, y = siamese_pairs(walks)
    assert (s1[y == 0] == np.repeat(walks[:, 0], 10)).all() and int(y.sum()) == 2368 * 10
    noise = pair_noise(s1, s2, y, world.step_distances)
    assert 0.35 < noise["unachievable_within"] < 0.6  # about half the "unachievable" pairs are within 10 steps
    assert noise["achievable_beyond"] == 0.0  # 10 steps never reach beyond 10 steps
    c1, c2, cy = siamese_pairs(walks, drop_near=10, distances=world.step_distances)
    assert pair_noise(c1, c2, cy, world.step_distances)["unachievable_within"] == 0.0
    assert int((cy == 0).sum()) == 23680
    with pytest.raises(ConfigError, match="step_distances"):
        siamese_pairs(walks, drop_near=10)
    with pytest.raises(ConfigError):
        siamese_pairs(walks, first=150, last=100)
