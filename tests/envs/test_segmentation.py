"""The segmentation stand-in: ground truth, seeded errors at their rates, valid top-3 sets."""

from __future__ import annotations

import numpy as np
import pytest

from kgnav.envs.segmentation import SegmentationNoise, segment
from kgnav.errors import ConfigError


def test_ground_truth_and_noise_rates() -> None:
    rng = np.random.default_rng(0)
    labels = rng.integers(-1, 40, (120, 160))
    top, conf = segment(labels, 40, None)
    assert (top[..., 0] == np.where(labels >= 0, labels, -1)).all() and (conf[..., 0] == (labels >= 0)).all()
    noise = SegmentationNoise(confusion=0.0, flip=0.1, miss=0.2)
    top, conf = segment(labels, 40, noise, episode_seed=1, frame_seed=2)
    seen = labels >= 0
    kept = top[..., 0] >= 0
    assert abs(1 - kept[seen].mean() - 0.2) < 0.02 and not kept[~seen].any()
    assert abs((top[..., 0] != labels)[kept].mean() - 0.1) < 0.02
    assert (conf >= 0).all() and (conf.sum(-1) <= 1 + 1e-6).all() and (np.diff(conf, axis=-1) <= 1e-7).all()
    distinct = top[kept]
    assert (distinct[:, 0] != distinct[:, 1]).all() and (distinct[:, 0] != distinct[:, 2]).all()
    again = segment(labels, 40, noise, episode_seed=1, frame_seed=2)
    assert (again[0] == top).all() and (again[1] == conf).all()


def test_a_confused_class_stays_confused_over_an_episode() -> None:
    labels = np.full((10, 10), 7)
    noise = SegmentationNoise(confusion=1.0, flip=0.0, miss=0.0)
    a, _ = segment(labels, 40, noise, episode_seed=3, frame_seed=0)
    b, _ = segment(labels, 40, noise, episode_seed=3, frame_seed=9)
    assert (a[..., 0] != 7).all() and (a[..., 0] == b[..., 0]).all() and (a[..., 1] == 7).all()


def test_rates_are_probabilities() -> None:
    with pytest.raises(ConfigError, match="miss"):
        SegmentationNoise(miss=1.5)
