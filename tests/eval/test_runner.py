"""The rollout runner: the same records in-process, across processes and on Ray; predictions kgnav eval scores."""

from __future__ import annotations

from pathlib import Path

import pytest

from kgnav.eval.runner import RunSpec, run, score

SPEC = RunSpec("house", "knowledge", {"seed": 4, "episodes": 24, "per_house": 6}, seed=4)


@pytest.fixture(scope="module")
def serial():  # type: ignore[no-untyped-def]
    return run(SPEC)


def test_records_and_predictions(serial) -> None:  # type: ignore[no-untyped-def]
    assert list(serial.records["episode"]) == list(range(24))
    assert len(serial.predictions) == 24 and {"instr_id", "trajectory", "pred_objid"} <= set(serial.predictions[0])
    assert serial.summary["sr"] == pytest.approx(serial.records["sr"].mean())


def test_same_seed_same_results(serial) -> None:  # type: ignore[no-untyped-def]
    assert run(SPEC).records.equals(serial.records)
    other = run(RunSpec("house", "random", SPEC.env_kwargs, seed=5))
    assert not other.records.equals(serial.records)


def test_processes_match(serial) -> None:  # type: ignore[no-untyped-def]
    assert run(SPEC, workers=2).records.equals(serial.records)


def test_ray_matches(serial) -> None:  # type: ignore[no-untyped-def]
    ray = pytest.importorskip("ray", reason="pip install 'kgnav[distributed]' to run on Ray")
    try:
        result = run(SPEC, workers=2, ray=True)
    finally:
        ray.shutdown()
    assert result.records.equals(serial.records)
    assert result.predictions == serial.predictions


def test_the_env_metrics_are_kgnav_eval_metrics(serial) -> None:  # type: ignore[no-untyped-def]
    scored = score(SPEC, serial)
    for key in ("sr", "spl", "osr", "tl", "rgs", "rgspl"):
        assert scored.summary[key] == pytest.approx(serial.summary[key]), key


def test_oracle_through_kgnav_eval_on_r2r_and_reverie(mp3d_dir: Path, vln_dir: Path) -> None:
    for env in ("r2r", "reverie"):
        spec = RunSpec(env, "oracle", {"split": "val_unseen", "connectivity": str(mp3d_dir)})
        result = run(spec, episodes=range(0, 2000, 10))
        scored = score(spec, result)
        assert scored.summary["sr"] == 1.0, env
        if env == "reverie":
            assert scored.summary["rgs"] == 1.0


def test_bad_arguments() -> None:
    from kgnav.errors import ConfigError

    with pytest.raises(ConfigError):
        run(SPEC, workers=0)
    with pytest.raises(ConfigError):
        run(SPEC, episodes=0)


@pytest.fixture(scope="module")
def azhp_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> str:
    import torch

    from kgnav.systems.azhp.model import AZHPConfig, AZHPModel, save_model

    torch.manual_seed(0)
    config = AZHPConfig(variant="full", dim=32, width=16, heads=2, layers=2)
    model = AZHPModel(config)
    with torch.no_grad():  # stop sometimes, so that episodes end at different steps and slots restart apart
        model.navigator.stop[2].bias.fill_(0.3)
    return str(save_model(tmp_path_factory.mktemp("azhp"), model))


@pytest.mark.parametrize("wrappers", [(), ("assistant",)], ids=["bare", "assistant"])
def test_lockstep_runs_the_episodes_of_the_one_at_a_time_run(azhp_checkpoint: str, wrappers: tuple[str, ...]) -> None:
    """A slot agent in lock-step: every episode's record, diagnostics and trajectory as one at a time."""
    env = {"seed": 2, "episodes": 14, "per_house": 7, "max_steps": 12}
    one = run(RunSpec("house", "azhp", env, {"checkpoint": azhp_checkpoint}, seed=3, wrappers=wrappers))
    spec = RunSpec("house", "azhp", env, {"checkpoint": azhp_checkpoint}, seed=3, wrappers=wrappers, lockstep=4)
    batched = run(spec)  # 4 slots for 14 episodes: slots restart with the next episode
    assert batched.records.equals(one.records)
    assert batched.predictions == one.predictions
    assert {"diag_partitions", "steps"} <= set(batched.records.columns) and one.records["steps"].nunique() > 1
    assert ("asks" in batched.records.columns) == bool(wrappers)
    apart = run(spec, workers=2)  # each process streams its half in lock-step
    assert apart.records.equals(one.records) and apart.predictions == one.predictions


def test_lockstep_needs_a_slot_agent() -> None:
    from kgnav.errors import ConfigError

    with pytest.raises(ConfigError, match="one episode at a time"):
        run(RunSpec("house", "knowledge", {"episodes": 4}, lockstep=2))
    with pytest.raises(ConfigError, match="lockstep"):
        RunSpec("house", "azhp", lockstep=0)
