"""AKCR-AH on the shared loop: tiny runs of the variants, the agent behind the contract, checkpoint checks."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import torch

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


def test_no_query_never_asks_and_no_knowledge_keeps_the_room_reasoning(
    tmp_path: Path, knowledge_data_dir: Path
) -> None:
    """NQ never asks; NK is AK without the external graph: the room loss stays, the enrichment goes."""
    from kgnav.systems.akcr.learner import tiny_run, train_akcr

    train_akcr(tiny_run("NQ"), tmp_path / "nq", iterations=1, threads=1, quiet=True)
    train_akcr(tiny_run("NK"), tmp_path / "nk", iterations=1, threads=1, quiet=True)
    nq, nk = pd.read_csv(tmp_path / "nq" / "log.csv"), pd.read_csv(tmp_path / "nk" / "log.csv")
    assert (nq["asks"] == 0).all() and nq["room"].notna().all()
    assert nk["room"].notna().all() and (nk["asks"] > 0).all() and set(nk["phase"]) == {"il+room"}
    assert nq["enrichment_entropy"].between(0, 1).all() and nk["enrichment_entropy"].isna().all()
    assert (nk["confidence_spread"] > 0).all()


def test_the_assisted_share_leaves_some_episodes_unhelped(knowledge_data_dir: Path) -> None:
    """``assisted``: only that share of a batch's episodes may ask; the others run on the policy alone."""
    from dataclasses import replace

    from kgnav.systems.akcr.learner import AKCRLearner, tiny_run

    for share in (0.0, 0.5):
        learner = AKCRLearner(replace(tiny_run("AK"), batch=8, assisted=share), seed=0)
        learner.update(0, "il+room")
        budgets = [a.rules.budget for a in learner.assistants]
        assert set(budgets) <= {0, 10} and (sum(budgets) == 0) == (share == 0.0)
        if share == 0.0:
            assert learner.update(1, "il+room").logs["asks"] == 0
    from kgnav.systems.akcr.config import Config

    with pytest.raises(ConfigError, match="assisted"):
        Config(out=Path("x"), assisted=1.5)


def test_greedy_rollouts_take_the_argmax_and_sampled_ones_draw(knowledge_data_dir: Path) -> None:
    """``rollout``: greedy training episodes do not depend on the sampling RNG; sampled ones do."""
    from dataclasses import replace

    from kgnav.systems.akcr.learner import AKCRLearner, tiny_run

    def walked(rollout: str, draws: int) -> tuple[int, float]:
        learner = AKCRLearner(replace(tiny_run("NQ"), batch=8, rollout=rollout), seed=0)
        torch.manual_seed(draws)  # the draws of the sampled actions
        update = learner.update(0, "il+room")
        return update.env_steps, round(update.logs["il"], 6)

    assert walked("greedy", 1) == walked("greedy", 2)
    assert len({walked("sample", k) for k in (1, 2, 3)}) > 1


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


def test_a_run_saved_before_the_routed_path_loads_as_the_paper_path(tmp_path: Path, knowledge_data_dir: Path) -> None:
    """Runs whose config has no ``knowledge_path`` hold the paper path's modules: they load as it, weights intact."""
    import torch

    from kgnav.envs import make
    from kgnav.nn.checkpoint import WEIGHTS, mark_complete, save_weights
    from kgnav.systems.akcr.model import AKCRConfig, AKCRModel
    from kgnav.systems.akcr.policy import knowledge_inputs, load_akcr

    vocabulary = make("asknav", seed=2, episodes=3, per_house=3).vocabulary  # type: ignore[attr-defined]
    inputs, _ = knowledge_inputs(vocabulary.labels, vocabulary.rooms)
    for variant in ("AK", "vnla-direct"):
        cfg = AKCRConfig(variant=variant, width=16, hidden=16, confidence=4, heads=2, knowledge_path="paper")  # type: ignore[arg-type]
        model = AKCRModel(cfg, inputs)
        old = {
            k: v
            for k, v in cfg.to_dict().items()
            if k not in ("knowledge_path", "neighbours", "room_self", "enrich_tau")
        }
        folder = tmp_path / variant
        folder.mkdir()
        meta = {"system": "akcr", "config": old, "labels": list(inputs.labels), "rooms": list(inputs.rooms)}
        save_weights(folder / WEIGHTS, model.state_dict(), meta)
        mark_complete(folder, {"system": "akcr"})
        loaded, _ = load_akcr(folder)
        assert loaded.config.knowledge_path == "paper"
        for name, value in model.state_dict().items():
            assert torch.equal(loaded.state_dict()[name], value)
