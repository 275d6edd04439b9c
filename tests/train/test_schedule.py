"""The shared loop's learning-rate schedule (``LoopSpec.lr_end``): linear to its end, exact across a resume."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import torch

from kgnav.errors import ConfigError
from kgnav.nn.checkpoint import read_checkpoint, read_weights
from kgnav.train.loop import train_loop
from kgnav.train.spec import LoopSpec
from tests.train.test_parallel import Regression


def test_the_learning_rate_falls_linearly_to_its_end_factor(tmp_path: Path) -> None:
    train_loop(Regression(), LoopSpec(iterations=10, lr=0.1, lr_end=0.2, threads=1), tmp_path, quiet=True)
    group = read_checkpoint(tmp_path / "state.pt")["optimizer"]["param_groups"][0]
    assert group["initial_lr"] == 0.1
    assert group["lr"] == pytest.approx(0.1 * (1 - 0.8 * 9 / 10))  # the last update's, step 9 of 10


def test_a_paused_scheduled_run_resumes_onto_the_straight_ones_weights(tmp_path: Path) -> None:
    spec = LoopSpec(iterations=6, lr=0.05, lr_end=0.0, threads=1, checkpoint_every=1)
    train_loop(Regression(), spec, tmp_path / "straight", quiet=True)
    train_loop(Regression(), LoopSpec(**{**spec.__dict__, "pause_at": 3}), tmp_path / "paused", quiet=True)
    train_loop(Regression(), spec, tmp_path / "paused", quiet=True)
    a, b = (list(read_weights(tmp_path / f, allow_partial=True)[0].values()) for f in ("straight", "paused"))
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    s, p = (pd.read_csv(tmp_path / f / "log.csv") for f in ("straight", "paused"))
    assert p["mse"].tolist() == s["mse"].tolist()


def test_a_constant_rate_differs_from_a_decayed_one(tmp_path: Path) -> None:
    train_loop(Regression(), LoopSpec(iterations=6, lr=0.05, threads=1), tmp_path / "flat", quiet=True)
    train_loop(Regression(), LoopSpec(iterations=6, lr=0.05, lr_end=0.0, threads=1), tmp_path / "decay", quiet=True)
    flat, decay = (pd.read_csv(tmp_path / f / "log.csv")["mse"] for f in ("flat", "decay"))
    assert flat.iloc[0] == decay.iloc[0] and flat.iloc[-1] != decay.iloc[-1]


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_an_end_factor_outside_zero_one_is_refused(bad: float) -> None:
    with pytest.raises(ConfigError, match="lr_end"):
        LoopSpec(lr_end=bad)
