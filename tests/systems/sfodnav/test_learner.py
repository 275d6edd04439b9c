"""SF-ODNav's training stages on the shared loop, its planner, its CLI and its refusals (tiny configurations)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch

from kgnav.cli import main
from kgnav.envs.grid_env import layout
from kgnav.envs.grid_images import ImageConfig
from kgnav.errors import ConfigError, UnknownComponent
from kgnav.eval.runner import RunSpec, run
from kgnav.systems.sfodnav.encoder import SFConfig
from kgnav.systems.sfodnav.evaluate import evaluate_sfodnav
from kgnav.systems.sfodnav.learner import SuccessorLearner, train_sfodnav
from kgnav.systems.sfodnav.model import VARIANTS, SFODNavConfig, augment, check_matches, load_sfodnav

TINY = SFODNavConfig(
    world="X2",
    image=ImageConfig(variants=2),
    sf=SFConfig(dim=16, sigma=0.02),
    channels=8,
    hidden=16,
    pair_batch=8,
    sf_batch=16,
    target_every=2,
    augment_copies=1,
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sfodnav") / "run"
    train_sfodnav(TINY, out, encoder_iterations=3, sf_iterations=4, seed=0, quiet=True)
    return out


def test_both_stages_write_logs_checkpoints_and_the_model(tiny_run: Path) -> None:
    for stage, rows, column in (("encoder", 3, "l_c"), ("sf", 4, "l_sf")):
        with (tiny_run / stage / "log.csv").open() as fh:
            log = list(csv.DictReader(fh))
        assert len(log) == rows and all(float(r[column]) >= 0 for r in log)
        assert (tiny_run / stage / "COMPLETE").is_file()
    model = load_sfodnav(tiny_run)
    assert model.config == TINY
    assert model.psi(np.zeros((3, 32, 96, 3), np.uint8)).shape == (3, 4, 16)


def test_same_seed_same_weights(tmp_path: Path, tiny_run: Path) -> None:
    train_sfodnav(TINY, tmp_path / "again", encoder_iterations=3, sf_iterations=4, seed=0, quiet=True)
    a, b = load_sfodnav(tiny_run), load_sfodnav(tmp_path / "again")
    for x, y in zip(a.sf.state_dict().values(), b.sf.state_dict().values(), strict=True):
        assert torch.equal(x, y)


def test_the_planner_runs_through_the_runner_and_refuses_another_world(tiny_run: Path) -> None:
    spec = RunSpec("grid", "sfodnav", {"world": "X2", "episodes": 3, "max_steps": 20}, {"checkpoint": str(tiny_run)})
    result = run(spec, episodes=3)
    assert len(result.records) == 3 and result.summary["steps"] >= 1
    other = RunSpec("grid", "sfodnav", {"world": "env1", "episodes": 2}, {"checkpoint": str(tiny_run)})
    with pytest.raises(ConfigError, match=r"env1 \(the checkpoint .* was trained on X2"):
        run(other, episodes=1)


def test_the_planner_never_chooses_an_action_the_env_calls_invalid(tiny_run: Path) -> None:
    from kgnav.envs.grid_env import GridNavEnv
    from kgnav.systems.sfodnav.agent import SFODNavPlanner

    planner = SFODNavPlanner(tiny_run)
    env = GridNavEnv("X2", images=TINY.image, episodes=2)
    obs, info = env.reset(seed=0, options={"episode": 0})
    planner.reset(info["task"], obs, info, seed=0)
    best = int(planner.q_values(obs).argmax())
    masked = {**info, "valid_actions": np.arange(4) != best}  # the network's favourite made invalid
    assert planner.act(obs, masked) != best and planner.act(obs, info) == best


def test_image_size_mismatch_names_both(tiny_run: Path) -> None:
    model = load_sfodnav(tiny_run)
    with pytest.raises(ConfigError, match=r"64x128 \(the checkpoint here was trained on 32x96\)"):
        check_matches(model, "X2", (64, 128, 3), "here")


def test_bad_configurations_are_refused() -> None:
    with pytest.raises(UnknownComponent, match="sfodnav"):
        SFODNavConfig(variant="nope")
    with pytest.raises(UnknownComponent, match="env1"):
        SFODNavConfig(world="env3")
    with pytest.raises(ConfigError, match="gamma"):
        SFConfig(gamma=1.0)
    assert VARIANTS["no-multistep"].n_step == 1 and VARIANTS["sfodnav"].n_step == 3


def test_pi_bar_draws_valid_actions_uniformly(tiny_run: Path) -> None:
    learner = SuccessorLearner(TINY, load_sfodnav(tiny_run).encoder, seed=0)
    world = layout("X2")
    wall = int(np.flatnonzero((world.transitions < 0).any(1))[0])  # a state facing the edge
    draws = learner._valid_action(torch.full((6000,), wall)).numpy()
    valid = np.flatnonzero(world.transitions[wall] >= 0)
    assert set(np.unique(draws)) == set(valid.tolist())
    freq = np.bincount(draws, minlength=4)[valid] / len(draws)
    assert np.allclose(freq, 1 / len(valid), atol=0.03)


def test_encoder_pairs_face_the_origin_and_reconstruction_targets_the_original() -> None:
    from dataclasses import replace

    from kgnav.systems.sfodnav.learner import EncoderLearner
    from kgnav.systems.sfodnav.model import to_tensor, world_images

    same, rule = EncoderLearner(TINY, 0), EncoderLearner(replace(TINY, same_heading=False), 0)
    for learner in (same, rule):
        near = learner.pairs[learner.pairs[:, 3] == 0]
        facing = float(np.mean(near[:, 1] % 4 == near[:, 2] % 4))
        assert facing == 1.0 if learner is same else facing < 0.5, facing  # the rule: mostly other headings
    states = np.arange(6)
    original, augmented = same._batch(np.zeros(6, np.int64), states)
    renders = to_tensor(world_images("X2", TINY).reshape(-1, 32, 96, 3)).view(2, -1, 3, 32, 96)[:, states]
    assert all(any(torch.equal(original[k], renders[v, k]) for v in range(2)) for k in range(6))  # a render
    assert not torch.equal(original, augmented)  # the encoder sees the augmented copy; L_R targets the original


def test_augmentation_at_zero_strength_is_the_identity() -> None:
    x = torch.rand(2, 3, 32, 96)
    gen = torch.Generator().manual_seed(0)
    assert torch.allclose(augment(x, gen, strength=0.0), x, atol=1e-5)
    assert not torch.allclose(augment(x, gen), x, atol=1e-3)


def test_all_pairs_evaluation_counts_every_pair(tiny_run: Path) -> None:
    result = evaluate_sfodnav(load_sfodnav(tiny_run), "X2", TINY, appearance_seed=7, max_steps=10)
    s = layout("X2").num_states
    assert result["pairs"] == s * (s - 1) and 0 <= result["osr"] <= 1


def test_cli_trains_evaluates_and_renders(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    args = [
        "train",
        "sfodnav",
        "--world",
        "X2",
        "--variant",
        "dsfn",
        "--encoder-iterations",
        "2",
        "--iterations",
        "2",
        "--variants",
        "1",
        "--out",
        str(out),
        "--quiet",
        "--eval",
        "held-out",
    ]
    assert main(args) == 0
    assert (out / "weights.safetensors").is_file() and (out / "eval_held-out.json").is_file()
    png = tmp_path / "heat.png"
    assert (
        main(
            [
                "render",
                "--env",
                "grid",
                "--world",
                "X2",
                "--planner",
                "sfodnav",
                "--checkpoint",
                str(out),
                "--out",
                str(png),
            ]
        )
        == 0
    )
    assert png.stat().st_size > 1000
    assert main(["render", "--env", "grid", "--world", "X2", "--planner", "random", "--out", str(png)]) == 2
    assert "--planner sfodnav" in capsys.readouterr().err


def test_the_per_goal_dqn_learns_a_small_world_from_one_hot_states() -> None:
    from kgnav.graph.grid import GridWorld
    from kgnav.systems.sfodnav.dqn import DQNConfig, train_goal_dqn
    from kgnav.systems.sfodnav.pairs import roll_all

    world = GridWorld([9] * 9)  # 81 cells: most starts are more than 3 cells from a corner goal
    goals = np.array([0, world.num_states - 1])
    phi = torch.eye(world.num_states)
    actions = train_goal_dqn(world, phi, goals, DQNConfig(iterations=600, gamma=0.9), seed=0)
    learned = roll_all(world, actions, goals, max_steps=60).summary(world)
    stay = roll_all(world, np.full_like(actions, 2), goals, max_steps=60).summary(world)
    assert learned["osr"] > 0.9 > stay["osr"] + 0.5


def test_a_snapshot_of_the_sf_stage_is_a_whole_planner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--snapshot-every keeps the encoder with the SF layers: a learning-curve point loads as the planner."""
    out = tmp_path / "run"
    train = ["train", "sfodnav", "--world", "X2", "--variant", "dsfn", "--encoder-iterations", "2", "--iterations", "2"]
    assert main([*train, "--variants", "1", "--snapshot-every", "1", "--out", str(out), "--quiet"]) == 0
    snapshots = sorted((out / "sf" / "snapshots").glob("weights-*.safetensors"))
    assert [p.name for p in snapshots] == ["weights-000001.safetensors", "weights-000002.safetensors"]
    last = load_sfodnav(snapshots[-1], allow_partial=True)
    final = load_sfodnav(out)
    for a, b in zip(last.sf.state_dict().values(), final.sf.state_dict().values(), strict=True):
        assert torch.equal(a, b)  # the last snapshot is the trained network
    capsys.readouterr()
    run = ["run", "--env", "grid", "--world", "X2", "--planner", "sfodnav", "--episodes", "2", "--quiet"]
    assert main([*run, "--checkpoint", str(snapshots[0]), "--allow-partial", "--out", str(tmp_path / "p.json")]) == 0
