"""AKCR-AH on the shared loop: tiny runs of the variants, the agent behind the contract, checkpoint checks."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from kgnav.errors import ConfigError


@pytest.fixture(scope="module")
def tiny_ak(tmp_path_factory: pytest.TempPathFactory, knowledge_data_dir: Path) -> Path:
    from kgnav.systems.akcr.learner import tiny_run, train_akcr

    out = tmp_path_factory.mktemp("akcr") / "ak"
    train_akcr(tiny_run("AK"), out, iterations=2, seed=0, threads=1, quiet=True)
    return out


def test_the_full_model_learns_with_room_losses_and_asks(tiny_ak: Path) -> None:
    log = pd.read_csv(tiny_ak / "log.csv")
    assert len(log) == 2 and set(log["phase"]) == {"il+room"}
    assert (log["il"] > 0).all() and (log["room"] > 0).all() and (log["asks"] > 0).all()
    assert (tiny_ak / "weights.safetensors").is_file() and (tiny_ak / "COMPLETE").is_file()


def test_no_query_never_asks_and_no_knowledge_has_no_room_loss(tmp_path: Path, knowledge_data_dir: Path) -> None:
    from kgnav.systems.akcr.learner import tiny_run, train_akcr

    train_akcr(tiny_run("NQ"), tmp_path / "nq", iterations=1, threads=1, quiet=True)
    train_akcr(tiny_run("NK"), tmp_path / "nk", iterations=1, threads=1, quiet=True)
    nq, nk = pd.read_csv(tmp_path / "nq" / "log.csv"), pd.read_csv(tmp_path / "nk" / "log.csv")
    assert (nq["asks"] == 0).all() and nq["room"].notna().all()
    assert nk["room"].isna().all() and (nk["asks"] > 0).all() and set(nk["phase"]) == {"il"}


@pytest.mark.parametrize("actions", ["local", "global"])
def test_the_agent_runs_with_and_without_the_assistant(tiny_ak: Path, actions: str) -> None:
    from kgnav.eval.runner import RunSpec, run

    env = {"episodes": 40, "per_house": 10, "actions": actions}
    for wrappers in ((), ("assistant",)):
        spec = RunSpec("asknav", "akcr", env, {"checkpoint": str(tiny_ak)}, wrappers=wrappers)
        records = run(spec, episodes=3, quiet=True).records
        assert len(records) == 3 and records["sr"].between(0, 1).all()
        assert ("asks" in records) == bool(wrappers)


def test_batched_evaluation_reports_asks_per_rule(tiny_ak: Path) -> None:
    from kgnav.systems.akcr.evaluate import evaluate_akcr

    rows = evaluate_akcr(tiny_ak, "val_unseen", 6, batch=4, env={"per_house": 3})
    rules = ("arrive", "deviate", "uncertain", "unmoved", "why_not")
    assert len(rows) == 6 and all(r["asks"] == sum(r[f"ask_{k}"] for k in rules) for r in rows)


def test_a_checkpoint_of_another_vocabulary_is_refused(tiny_ak: Path) -> None:
    from kgnav.contract import TaskSpec, Vocabulary
    from kgnav.systems.akcr.policy import check_vocabulary, load_akcr

    _, saved = load_akcr(tiny_ak)
    task = TaskSpec("asknav", 26, 25, 0, False, "radius", 25, Vocabulary(("cup", "mug"), tuple(saved["rooms"])))
    with pytest.raises(ConfigError, match=r"labels.*in the env"):
        check_vocabulary(saved, task, str(tiny_ak))


@pytest.fixture(scope="module")
def tiny_lstm(tmp_path_factory: pytest.TempPathFactory, knowledge_data_dir: Path) -> Path:
    from kgnav.systems.akcr.learner import tiny_run, train_akcr

    out = tmp_path_factory.mktemp("akcr") / "vnla"
    train_akcr(tiny_run("vnla-direct"), out, iterations=1, threads=1, quiet=True)
    return out


@pytest.mark.parametrize(
    ("actions", "wrappers"), [("local", ("assistant",)), ("global", ("assistant",)), ("global", ())]
)
def test_lock_step_episodes_get_the_trajectories_of_single_ones(
    tiny_ak: Path, tiny_lstm: Path, actions: str, wrappers: tuple[str, ...]
) -> None:
    """``kgnav run --planner akcr --lockstep 4``: slots that start at their own times decide as if alone."""
    from kgnav.eval.runner import RunSpec, run

    env = {"episodes": 40, "per_house": 10, "actions": actions}
    for checkpoint in (tiny_ak, tiny_lstm):
        specs = [
            RunSpec("asknav", "akcr", env, {"checkpoint": str(checkpoint)}, seed=2, wrappers=wrappers, lockstep=k)
            for k in (1, 4)
        ]
        one, many = (run(spec, episodes=9, quiet=True) for spec in specs)
        assert one.predictions == many.predictions
        assert one.records["steps"].tolist() == many.records["steps"].tolist()
        if wrappers:  # the ask rules read each slot's distribution
            assert one.records["asks"].tolist() == many.records["asks"].tolist()
            assert one.records["asks"].sum() > 0
        if actions == "local":  # episodes end apart, so slots restart apart
            assert len(set(one.records["steps"])) > 1
