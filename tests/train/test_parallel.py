"""Data-parallel training (`train_parallel`): the averaged gradient is the whole batch's, resume is exact."""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import torch
from torch import nn

from kgnav.errors import ConfigError
from kgnav.nn.checkpoint import read_checkpoint, read_weights
from kgnav.train.loop import train_loop
from kgnav.train.parallel import train_parallel
from kgnav.train.spec import LoopSpec, Update


class Regression:
    """Least squares, 4 rows an update; a process fits its share of them (rows ``rank::world``)."""

    columns = ("mse",)

    def __init__(self, rank: int = 0, world: int = 1, noisy: bool = False) -> None:
        torch.manual_seed(0)
        self.model = nn.Linear(3, 1)
        g = torch.Generator().manual_seed(1)
        self.x, self.y = torch.randn(8, 3, generator=g), torch.randn(8, 1, generator=g)
        self.rank, self.world, self.noisy, self.cursor = rank, world, noisy, 0
        if rank:
            torch.manual_seed(1000 + rank)  # its own draws, as a learner's sampled actions

    def phase(self, iteration: int, budget: int) -> str:
        return "fit"

    def update(self, iteration: int, phase: str) -> Update:
        rows = [(self.cursor + k) % 8 for k in range(4)][self.rank :: self.world]
        self.cursor += 4
        target = self.y[rows] + (0.1 * torch.randn(len(rows), 1) if self.noisy else 0.0)
        loss = ((self.model(self.x[rows]) - target) ** 2).mean()
        return Update(loss, {"mse": float(loss.detach())}, env_steps=len(rows), episodes=1)

    def config(self) -> dict[str, Any]:
        return {"noisy": self.noisy}

    def state_dict(self) -> dict[str, Any]:
        return {"cursor": self.cursor}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.cursor = int(state["cursor"])


def _weights(folder: Path) -> list[torch.Tensor]:
    return list(read_weights(folder, allow_partial=True)[0].values())


def test_two_processes_take_the_steps_of_one_on_the_whole_batch(tmp_path: Path) -> None:
    spec = LoopSpec(iterations=6, lr=0.05, threads=1)
    train_loop(Regression(), spec, tmp_path / "one", quiet=True)
    train_parallel(Regression, LoopSpec(iterations=6, lr=0.05, threads=1, processes=2), tmp_path / "two")
    for a, b in zip(_weights(tmp_path / "one"), _weights(tmp_path / "two"), strict=True):
        assert torch.allclose(a, b, atol=1e-6) and not torch.equal(a, Regression().model.weight.data)
    one, two = pd.read_csv(tmp_path / "one" / "log.csv"), pd.read_csv(tmp_path / "two" / "log.csv")
    assert two["env_steps"].tolist() == one["env_steps"].tolist() == [4, 8, 12, 16, 20, 24]  # summed
    assert two["episodes"].tolist() == [2, 4, 6, 8, 10, 12]
    assert (two["mse"] - one["mse"]).abs().max() < 1e-5 and (two["loss"] - one["loss"]).abs().max() < 1e-5


def test_a_resumed_parallel_run_repeats_the_straight_one(tmp_path: Path) -> None:
    noisy = partial(Regression, noisy=True)  # every process draws from its own generator
    straight = LoopSpec(iterations=4, lr=0.05, threads=1, processes=2, checkpoint_every=1)
    train_parallel(noisy, straight, tmp_path / "straight")
    paused = LoopSpec(iterations=4, lr=0.05, threads=1, processes=2, checkpoint_every=1, pause_at=2)
    assert train_parallel(noisy, paused, tmp_path / "resumed")["iterations"] == 2
    assert len(read_checkpoint(tmp_path / "resumed" / "state.pt")["rngs"]) == 2
    train_parallel(noisy, straight, tmp_path / "resumed")
    for a, b in zip(_weights(tmp_path / "straight"), _weights(tmp_path / "resumed"), strict=True):
        assert torch.equal(a, b)
    s, r = pd.read_csv(tmp_path / "straight" / "log.csv"), pd.read_csv(tmp_path / "resumed" / "log.csv")
    assert r.drop(columns="elapsed_s").equals(s.drop(columns="elapsed_s"))
    with pytest.raises(ConfigError, match="config"):  # another number of processes is another run
        train_loop(noisy(), LoopSpec(iterations=4, lr=0.05, threads=1, checkpoint_every=1), tmp_path / "resumed")


def test_several_processes_need_train_parallel(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="train_parallel"):
        train_loop(Regression(), LoopSpec(iterations=1, processes=2), tmp_path)
    with pytest.raises(ConfigError, match="processes"):
        LoopSpec(processes=0)


def test_azhp_trains_in_two_processes_from_the_cli(tmp_path: Path) -> None:
    from kgnav.cli import main

    out = tmp_path / "azhp"
    assert (
        main(
            [
                "train",
                "azhp",
                "--pretrain-iterations",
                "0",
                "--env",
                "house",
                "--variant",
                "full",
                "--iterations",
                "2",
                "--batch",
                "4",
                "--dim",
                "32",
                "--episodes",
                "20",
                "--processes",
                "2",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    log = pd.read_csv(out / "log.csv")
    assert log["episodes"].tolist() == [4, 8] and log["env_steps"].iloc[-1] > 8  # both halves counted
    assert read_checkpoint(out / "state.pt")["run"]["loop"]["processes"] == 2


def test_a_run_saved_before_the_processes_option_resumes(tmp_path: Path) -> None:
    """A one-process run's saved configuration has no ``processes`` key, as runs saved before it had none."""
    train_loop(Regression(), LoopSpec(iterations=2, threads=1, pause_at=1), tmp_path, quiet=True)
    saved = read_checkpoint(tmp_path / "state.pt")
    assert "processes" not in saved["run"]["loop"] and "learners" not in saved
    assert train_loop(Regression(), LoopSpec(iterations=2, threads=1), tmp_path, quiet=True)["iterations"] == 2


def test_a_run_killed_after_its_checkpoint_logs_each_update_once(tmp_path: Path) -> None:
    """Updates after the last checkpoint are trained again on resume: the log keeps them once, not twice."""
    straight = LoopSpec(iterations=4, lr=0.05, threads=1, checkpoint_every=2)
    train_loop(Regression(), straight, tmp_path / "straight", quiet=True)
    paused = LoopSpec(iterations=4, lr=0.05, threads=1, checkpoint_every=2, pause_at=2)
    train_loop(Regression(), paused, tmp_path / "killed", quiet=True)
    log = tmp_path / "killed" / "log.csv"
    rows = log.read_text().splitlines()
    log.write_text("\n".join([*rows, rows[-1].replace("2,", "3,", 1)]) + "\n")  # update 3 logged, then killed
    train_loop(Regression(), straight, tmp_path / "killed", quiet=True)
    s, r = pd.read_csv(tmp_path / "straight" / "log.csv"), pd.read_csv(log)
    assert r["iteration"].tolist() == [1, 2, 3, 4]
    assert r.drop(columns="elapsed_s").equals(s.drop(columns="elapsed_s"))
