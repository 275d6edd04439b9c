"""Training the completion network on the shared loop, its weights, and the held-out table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kgnav.errors import ConfigError
from kgnav.metrics import confusion, segmentation_scores
from kgnav.systems.smcn.evaluate import completion_table, load_smcn
from kgnav.systems.smcn.learner import SMCNRun, class_weights, train_smcn
from kgnav.systems.smcn.model import SMCNConfig


def test_class_weights_favour_rare_categories_and_average_one_per_cell() -> None:
    targets = np.array([[0] * 90 + [1] * 9 + [2] + [255] * 5], np.uint8)
    w = class_weights(targets, 4).numpy()
    share = np.array([0.9, 0.09, 0.01, 0.0])
    assert w[2] > w[1] > w[0] and np.isclose((share * w).sum(), 1.0) and w[3] == 1.0
    assert (class_weights(targets, 4, "none").numpy() == 1).all()
    with pytest.raises(ConfigError):
        SMCNRun(class_weight="log")


def test_metrics_ignore_the_ignore_value() -> None:
    c = confusion(np.array([0, 1, 1, 0]), np.array([0, 1, 255, 1]), 2)
    assert c.sum() == 3
    s = segmentation_scores(c)
    assert np.isclose(s["accuracy"], 2 / 3) and np.isclose(s["miou"], 0.5)


def test_train_then_table(tmp_path: Path) -> None:
    run = SMCNRun(model=SMCNConfig(width=4), train_houses=2, walks=1, steps=6, batch=4, category_houses=2)
    summary = train_smcn(run, tmp_path, iterations=3, quiet=True)
    assert summary["iterations"] == 3 and (tmp_path / "log.csv").is_file()
    assert json.loads((tmp_path / "data.json").read_text())["samples"] == 2 * 1 * 2
    net, categories, loaded = load_smcn(tmp_path)
    assert loaded == run and len(categories.names) == 40 and net.config.width == 4
    table = completion_table(tmp_path, test_houses=1)
    names = [r["method"] for r in table["rows"]]
    assert names == ["SMCN (width 4)", "observed + floor", "nearest-label fill"]
    floor = table["rows"][1]
    assert 0.5 < floor["unobserved_acc"] <= 1.0  # the house is mostly floor
    assert json.loads((tmp_path / "table.json").read_text())["samples"] == 2


def test_narrow_networks_train_in_the_standard_layout_on_cpu() -> None:
    """oneDNN's channels-last 1 x 1 strided backward corrupts memory below 6 input channels on AVX2 CPUs, so
    a network narrower than CHANNELS_LAST_MIN_WIDTH trains in the standard layout, its input contiguous
    (one_hot_map's own strides are channels-last ones); the default width keeps mkldnn's layout."""
    import torch

    from kgnav.envs.completion import CompletionCategories
    from kgnav.envs.objectnav_tasks import ObjectNavTasks
    from kgnav.systems.smcn.learner import CHANNELS_LAST_MIN_WIDTH, SMCNLearner

    names = ["floor", "wall", *(f"c{i}" for i in range(37)), "other object"]
    categories = CompletionCategories.from_names(names, ObjectNavTasks(seed=0).classes)
    rng = np.random.default_rng(0)
    inputs = rng.integers(0, 41, (6, 32, 32)).astype(np.uint8)
    targets = rng.integers(0, 40, (6, 32, 32)).astype(np.uint8)
    seen = {}
    for width in (4, 16):
        run = SMCNRun(model=SMCNConfig(width=width), batch=2)
        learner = SMCNLearner(run, inputs, targets, categories, "cpu", budget=3, seed=0)
        stem = learner.net.stem[0].weight
        seen[width] = (learner.channels_last, stem.is_contiguous(memory_format=torch.channels_last))
        for i in range(3):  # the narrow one crashed or hung here in the channels-last layout
            update = learner.update(i, "completion")
            learner.optimizer.zero_grad()
            update.loss.backward()
            learner.optimizer.step()
            assert torch.isfinite(update.loss)
    assert 4 < CHANNELS_LAST_MIN_WIDTH <= 16
    assert seen == {4: (False, False), 16: (True, True)}
