"""Data-parallel training (`train_parallel`): the averaged gradient is the whole batch's, resume is exact."""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import torch
from torch import nn

from kgnav.errors import ConfigError, LearnerLost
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


AZHP_TINY = (
    *("train", "azhp", "--pretrain-iterations", "0", "--env", "house", "--variant", "full", "--iterations", "2"),
    *("--batch", "4", "--dim", "32", "--episodes", "20", "--processes", "2", "--quiet"),
)
"""Two fine-tuning updates of a small AZHP in two processes."""


def test_azhp_trains_in_two_processes_from_the_cli(tmp_path: Path) -> None:
    from kgnav.cli import main

    out = tmp_path / "azhp"
    assert main([*AZHP_TINY, "--out", str(out)]) == 0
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


def test_two_learners_on_ray_take_the_steps_of_one_on_the_whole_batch(tmp_path: Path) -> None:
    """Rank 1 as a Ray task on a local cluster: the same weights and log as one process on the whole batch."""
    pytest.importorskip("ray", reason="Ray trains across machines: pip install 'kgnav[distributed]'")
    import sys

    import ray

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # this file is not importable on the workers

    spec = LoopSpec(iterations=6, lr=0.05, threads=1)
    train_loop(Regression(), spec, tmp_path / "one", quiet=True)
    try:
        two = LoopSpec(iterations=6, lr=0.05, threads=1, processes=2)
        train_parallel(Regression, two, tmp_path / "ray", quiet=True, ray="local")
        for a, b in zip(_weights(tmp_path / "one"), _weights(tmp_path / "ray"), strict=True):
            assert torch.allclose(a, b, atol=1e-6) and not torch.equal(a, Regression().model.weight.data)
        one, on_ray = pd.read_csv(tmp_path / "one" / "log.csv"), pd.read_csv(tmp_path / "ray" / "log.csv")
        assert on_ray["env_steps"].tolist() == one["env_steps"].tolist()
        assert (on_ray["loss"] - one["loss"]).abs().max() < 1e-5
        # a run begun on Ray resumes in local processes (where it runs is not part of the run)
        longer = LoopSpec(iterations=8, lr=0.05, threads=1, processes=2, extend=True)
        assert train_parallel(Regression, longer, tmp_path / "ray", quiet=True)["iterations"] == 8
    finally:
        ray.shutdown()
    with pytest.raises(ConfigError, match="2 or more processes"):
        train_parallel(Regression, spec, tmp_path / "solo", ray="local")


class Dies(Regression):
    """Rank 1 dies at its fourth update the first time it runs (``marker`` is created then)."""

    def __init__(self, rank: int = 0, world: int = 1, marker: str = "") -> None:
        super().__init__(rank, world)
        self.marker = Path(marker)

    def update(self, iteration: int, phase: str) -> Update:
        if self.rank == 1 and iteration == 3 and not self.marker.exists():
            import os

            self.marker.touch()
            os._exit(1)  # the learner's process is gone, as a lost node's
        return super().update(iteration, phase)


def test_a_learner_lost_on_ray_leaves_the_last_checkpoint_and_the_run_resumes(tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="Ray trains across machines: pip install 'kgnav[distributed]'")
    import sys

    import ray

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    spec = LoopSpec(iterations=6, lr=0.05, threads=1, processes=2, checkpoint_every=1)
    straight = tmp_path / "straight"
    train_parallel(Regression, spec, straight, quiet=True)
    factory = partial(Dies, marker=str(tmp_path / "died"))
    run = tmp_path / "run"
    try:
        with pytest.raises(LearnerLost, match="rank 1 stopped mid-run .* checkpoint at update 3: run the same command"):
            train_parallel(factory, spec, run, quiet=True, ray="local")
        assert (tmp_path / "died").exists()
        assert read_checkpoint(run / "state.pt")["state"]["iteration"] == 3  # the updates all learners finished
        assert train_parallel(factory, spec, run, quiet=True, ray="local")["iterations"] == 6
    finally:
        ray.shutdown()
    for a, b in zip(_weights(straight), _weights(run), strict=True):
        assert torch.allclose(a, b, atol=1e-6)
    logged = pd.read_csv(run / "log.csv")
    assert logged["iteration"].tolist() == list(range(1, 7))  # each update logged once


def test_azhp_on_ray_trains_the_run_of_two_local_processes(tmp_path: Path) -> None:
    """`kgnav train azhp --processes 2 --ray local`: rank 1 on a local Ray cluster, the same run as without Ray."""
    pytest.importorskip("ray", reason="Ray trains across machines: pip install 'kgnav[distributed]'")
    import ray

    from kgnav.cli import main

    assert main([*AZHP_TINY, "--out", str(tmp_path / "local")]) == 0
    try:
        assert main([*AZHP_TINY, "--ray", "local", "--out", str(tmp_path / "ray")]) == 0
    finally:
        ray.shutdown()
    for a, b in zip(_weights(tmp_path / "local"), _weights(tmp_path / "ray"), strict=True):
        assert torch.equal(a, b)
    here, there = (pd.read_csv(tmp_path / k / "log.csv").drop(columns="elapsed_s") for k in ("local", "ray"))
    assert there.equals(here) and there["episodes"].tolist() == [4, 8]
