"""HSPNav's Double DQN: eq. 1's target, graph batching, and a tiny run on the shared loop."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from torch import nn

from kgnav.errors import ConfigError
from kgnav.nn.checkpoint import WEIGHTS, mark_complete, read_weights, save_weights
from kgnav.systems.hspnav.learner import GAMMA, HSPNavRun, train_hspnav
from kgnav.systems.hspnav.losses import double_dqn_loss
from kgnav.systems.hspnav.model import HSPNavConfig
from kgnav.systems.hspnav.perception import HSPNavState, batch_states, centre_pixel


def _tiny(map_size: int = 16, **fields: Any) -> HSPNavRun:
    """A run of one env over two episodes of true labels, −GSP, small enough for a unit test."""
    base = {"envs": 1, "episodes": 2, "warmup": 2, "batch": 2, "replay": 20, "max_steps": 4, "category_houses": 2}
    model = HSPNavConfig(map_size=map_size, dim=16, gsp=False, map_blocks=0)
    return HSPNavRun(model=model, gt_semantics=True, **{**base, **fields})


class _Fixed(nn.Module):
    """Returns a fixed Q table (a row per sample) whatever the input."""

    def __init__(self, table: torch.Tensor) -> None:
        super().__init__()
        self.table = table

    def forward(self, **_: torch.Tensor) -> torch.Tensor:
        return self.table


def test_the_double_dqn_target_takes_the_online_argmax_valued_by_the_target_net() -> None:
    m = 4  # 16 actions, the centre pixel (2 * 4 + 2 = 10) excluded from argmax
    online_next = torch.zeros(2, 16)
    online_next[0, 10] = 9.0  # the centre: never chosen
    online_next[0, 3] = 5.0
    online_next[1, 7] = 1.0
    target_next = torch.arange(32, dtype=torch.float32).reshape(2, 16)

    class Online(nn.Module):
        calls = 0

        def forward(self, **_: torch.Tensor) -> torch.Tensor:
            Online.calls += 1
            return torch.ones(2, 16, requires_grad=True) if Online.calls == 1 else online_next

    loss, y = double_dqn_loss(
        Online(),
        _Fixed(target_next),
        {},
        torch.tensor([0, 1]),
        torch.tensor([1.0, -0.5]),
        {},
        torch.tensor([0.0, 1.0]),
        GAMMA,
        m,
    )
    assert math.isclose(
        float(y[0]), 1.0 + GAMMA * 3.0, rel_tol=1e-6
    )  # a* = 3 (not the centre), valued by the target: 3
    assert math.isclose(float(y[1]), -0.5)  # done: no bootstrap
    huber = lambda d: 0.5 * d * d if abs(d) < 1 else abs(d) - 0.5  # noqa: E731
    assert math.isclose(float(loss.detach()), (huber(1.0 - float(y[0])) + huber(1.0 - float(y[1]))) / 2, rel_tol=1e-6)


def test_graphs_are_batched_with_offsets() -> None:
    def state(nodes: int, goal: int) -> HSPNavState:
        edges = np.array([[0, 1], [1, 0]]) if nodes > 1 else np.zeros((2, 0), np.int64)
        return HSPNavState(
            np.zeros((8, 8), np.uint8),
            goal,
            np.ones((nodes, 5), np.float32),
            edges,
            np.ones((edges.shape[1], 3), np.float32),
        )

    b = batch_states([state(2, 1), state(0, 2), state(3, 0)], classes=4, device="cpu")
    assert b["local"].shape == (3, 5, 8, 8) and b["goal"].tolist() == [1, 2, 0]
    assert b["x"].shape == (5, 5) and b["batch"].tolist() == [0, 0, 2, 2, 2]
    assert b["edge_index"].tolist() == [[0, 1, 2, 3], [1, 0, 3, 2]]


def test_a_tiny_run_learns_on_the_shared_loop(tmp_path: Path) -> None:
    run = HSPNavRun(
        model=HSPNavConfig(map_size=32, dim=16),
        envs=2,
        episodes=6,
        warmup=8,
        batch=4,
        replay=40,
        max_steps=12,
        category_houses=4,
        gt_semantics=True,
    )
    summary = train_hspnav(run, tmp_path, iterations=14, quiet=True)
    assert summary["iterations"] == 14 and summary["env_steps"] == 28 and summary["episodes"] >= 2
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    assert rows[0]["phase"] == "collect" and rows[-1]["phase"] == "ddqn"
    assert all(np.isfinite(float(r["loss"])) for r in rows if r["phase"] == "ddqn" and r["loss"] != "nan")
    assert float(rows[0]["epsilon"]) == 1.0 and float(rows[-1]["epsilon"]) < 0.5
    with pytest.raises(ConfigError):
        HSPNavRun(batch=0)


def test_a_run_records_each_goals_map_channel_and_an_older_run_loads_with_the_token_goal(tmp_path: Path) -> None:
    from kgnav.envs.objectnav import GOALS
    from kgnav.systems.hspnav.agent import load_hspnav

    run = HSPNavRun(
        model=HSPNavConfig(map_size=32, dim=16),
        envs=1,
        episodes=2,
        warmup=2,
        batch=2,
        replay=10,
        max_steps=4,
        category_houses=3,
        gt_semantics=True,
    )
    train_hspnav(run, tmp_path / "new", iterations=3, quiet=True)
    _, config, _, categories = load_hspnav(tmp_path / "new")
    assert config.goal_input == "mask" and [categories.names[g] for g in config.goal_categories] == list(GOALS)
    tensors, meta = read_weights(tmp_path / "new")
    model = meta["run"]["learner"]["model"]
    del model["goal_input"], model["goal_categories"]  # as a run written before the option
    tensors["encoder.0.weight"] = tensors["encoder.0.weight"][:, : config.classes + 1]  # the map channels only
    (tmp_path / "old").mkdir()
    save_weights(tmp_path / "old" / WEIGHTS, tensors, meta)
    mark_complete(tmp_path / "old", {})
    _, old, _, _ = load_hspnav(tmp_path / "old")
    assert old.goal_input == "token" and old.goal_categories == ()


@pytest.mark.parametrize("augment", [False, True])
def test_a_teacher_phase_regresses_the_whole_q_map_then_double_dqn_takes_over(tmp_path: Path, augment: bool) -> None:
    run = HSPNavRun(
        model=HSPNavConfig(map_size=16, dim=16, gsp=False),
        envs=2,
        episodes=6,
        warmup=4,
        batch=4,
        replay=40,
        max_steps=12,
        category_houses=4,
        gt_semantics=True,
        teacher=10,
        eps_start=0.2,
        augment=augment,
    )
    train_hspnav(run, tmp_path, iterations=16, quiet=True)
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    phases = [r["phase"] for r in rows]
    assert phases[0] == "collect" and phases[-1] == "ddqn" and "teacher" in phases
    assert phases.index("ddqn") == 10 and "teacher" not in phases[10:]
    taught = [r for r in rows if r["phase"] == "teacher"]
    assert float(rows[0]["beta"]) == 1.0 and all(0.0 < float(r["beta"]) < 1.0 for r in taught)
    assert all(float(r["gap"]) > 0.0 and float(r["q"]) > 1.0 for r in taught)  # the oracle's values
    assert float(rows[10]["epsilon"]) == pytest.approx(0.2) and rows[10]["beta"] == "nan"
    with pytest.raises(ConfigError, match="eps_start"):
        HSPNavRun(eps_start=0.05)
    with pytest.raises(ConfigError, match="teacher"):
        HSPNavRun(teacher=-1)


def test_the_teacher_loss_is_the_huber_loss_over_the_movable_pixels() -> None:
    from kgnav.systems.hspnav.losses import teacher_q_loss

    q = torch.zeros(2, 16)
    values = torch.ones(2, 16)
    values[:, 10] = 100.0  # the centre (stop) of a 4 x 4 map: not regressed
    values[1, 0] = 3.0
    loss = teacher_q_loss(_Fixed(q), {}, values, 4)
    assert math.isclose(float(loss), (29 * 0.5 + 2.5) / 30, rel_tol=1e-6)


def test_the_advantage_form_splits_each_states_mean_from_the_pixels_offsets() -> None:
    from kgnav.systems.hspnav.losses import teacher_q_loss

    def huber(d: np.ndarray) -> float:
        a = np.abs(d)
        return float(np.where(a < 1, 0.5 * d * d, a - 0.5).mean())

    values = torch.ones(2, 16)
    values[1, 0] = 3.0
    values[:, 10] = 100.0  # the centre: not regressed
    q = torch.zeros(2, 16)
    q[0] = 7.0  # right offsets, the wrong mean: only the mean term
    v = np.delete(values.numpy(), 10, axis=1)
    mean = v.mean(1, keepdims=True)
    expected = huber(np.array([7.0, 0.0]) - mean[:, 0]) + huber(np.zeros_like(v) - (v - mean))
    assert math.isclose(float(teacher_q_loss(_Fixed(q), {}, values, 4, "advantage")), expected, rel_tol=1e-6)
    with pytest.raises(ConfigError, match="teacher_target"):
        teacher_q_loss(_Fixed(q), {}, values, 4, "logits")


def test_the_rank_loss_reads_the_order_of_the_values_not_their_level() -> None:
    from kgnav.systems.hspnav.losses import rank_loss, teacher_q_loss

    values = torch.tensor([[10.0, 10.1, 10.2, 10.0]])
    assert float(rank_loss(values + 5.0, values)) < 1e-6  # a shifted copy ranks the same: no loss
    wrong = torch.tensor([[10.2, 10.1, 10.0, 10.0]])  # the best pixel is the worst here
    assert float(rank_loss(wrong, values)) > 1.0
    right = values.clone().requires_grad_(True)
    rank_loss(right * 0.5, values).backward()  # a flattened ranking is pushed towards the teacher's best
    assert right.grad is not None and int(right.grad.argmin()) == 2
    q, v = torch.zeros(2, 16), torch.ones(2, 16)
    v[:, 3] = 1.2
    plain = float(teacher_q_loss(_Fixed(q), {}, v, 4, "values"))
    assert float(teacher_q_loss(_Fixed(q), {}, v, 4, "distill")) > plain  # the ranking's term on top


def test_the_q_map_starts_at_the_first_teacher_batchs_level_once(tmp_path: Path) -> None:
    from kgnav.systems.hspnav.learner import HSPNavLearner

    learner = HSPNavLearner(_tiny(teacher=6, teacher_target="distill", imitation=1.0), "cpu", 8, 0)
    bias = learner.net.decoder[-1].bias
    levels = []
    for i in range(8):
        update = learner.update(i, learner.phase(i, 8))
        levels.append(float(bias.detach()))
        if update.loss is not None and i >= 6:
            assert "imitation" in update.logs  # Double DQN with the teacher's ranking beside it
    assert learner.scaled and 5.0 < levels[-1] < 15.0  # the values' level (+10 success), set once
    assert len({round(v, 6) for v in levels[levels.index(levels[-1]) :]}) == 1
    assert learner.state_dict()["scaled"] is True


def test_imitation_needs_the_teacher_and_a_weight() -> None:
    with pytest.raises(ConfigError, match="imitation"):
        HSPNavRun(imitation=1.0)
    with pytest.raises(ConfigError, match="imitation"):
        HSPNavRun(teacher=10, imitation=float("nan"))
    HSPNavRun(teacher=10, imitation=0.5)


def test_the_graph_transformer_attends_over_a_self_loop_and_log_counts() -> None:
    from kgnav.systems.hspnav.model import HSPNavNet

    config = HSPNavConfig(classes=5, map_size=16, dim=16, node_dim=10, edge_dim=3, goals=2, goal_categories=(1, 4))
    x, ei = torch.randn(2, 10), torch.tensor([[0], [1]])
    attr = torch.tensor([[0.5, 300.0, 0.1]])
    args = (torch.zeros(1, 6, 16, 16), torch.tensor([0]), x, ei, attr, torch.tensor([0, 0]))
    torch.manual_seed(0)
    net = HSPNavNet(config)
    net(*args).sum().backward()
    key = net.blocks[0].lin_key.weight.grad
    assert key is not None and float(key.norm()) > 1e-3  # one neighbour and itself: a softmax of two
    torch.manual_seed(0)
    old = HSPNavNet(HSPNavConfig(**{**config.__dict__, "self_loops": False, "log_counts": False}))
    old(*args).sum().backward()
    grad = old.blocks[0].lin_key.weight.grad
    assert grad is None or float(grad.norm()) < 1e-6  # the runs before: one key, no gradient


def test_the_cli_hands_the_teacher_options_to_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from kgnav.cli import main

    args = [
        "train",
        "hspnav",
        "--no-gsp",
        "--iterations",
        "2",
        "--map-size",
        "16",
        "--dim",
        "16",
        "--episodes",
        "4",
        "--envs",
        "1",
        "--teacher",
        "2",
        "--teacher-target",
        "values",
        "--eps-start",
        "0.3",
        "--augment",
        "--threads",
        "1",
        "--quiet",
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 0
    run = json.loads((tmp_path / "config.json").read_text())["learner"]["run"]
    assert (run["teacher"], run["teacher_target"], run["eps_start"], run["augment"]) == (2, "values", 0.3, True)
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["iterations"] == 2


def test_a_quarter_turn_of_the_local_map_and_values_is_the_same_world_seen_with_the_heading_turned() -> None:
    import copy as copy_

    from kgnav.envs.objectnav import make_objectnav
    from kgnav.envs.objectnav_teacher import subgoal_values
    from kgnav.systems.hspnav.losses import dihedral
    from kgnav.systems.hspnav.perception import centre_pixel

    m = 16
    env = make_objectnav(seed=3, episodes=2, per_house=2, actions="subgoal", local_map=m)
    env.reset(seed=1, options={"episode": 1})
    for _ in range(3):  # a few moves: walls and floor around the robot
        env.step(int(np.argmax(np.delete(subgoal_values(env), env.stop_action))))
    x, y, theta = env.pose
    values = subgoal_values(env)
    ids = np.arange(m * m).reshape(m, m)
    local = (ids % 251).astype(np.uint8)
    compare = np.arange(m * m) != centre_pixel(m)  # stop, not a move: never regressed
    matched = []
    for quarter in (1, -1):
        turned = copy_.deepcopy(env)
        turned.pose = (x, y, theta + quarter * math.pi / 2)
        expected = subgoal_values(turned)
        for k in range(8):
            loc, val = dihedral(local, values, k)
            assert np.isnan(val).sum() == 1  # the centre's value, wherever it landed
            keep = compare & ~np.isnan(val)
            if np.allclose(val[keep], expected[keep], rtol=1e-6, atol=1e-6):
                matched.append((quarter, k))
                # the map's pixels went where their values went
                _, where = dihedral(local, ids.reshape(-1).astype(np.float32), k)
                moved = ~np.isnan(where)
                assert np.array_equal(loc.reshape(-1)[moved], local.reshape(-1)[where[moved].astype(int)])
    assert sorted(matched) == [(-1, 1), (1, 3)]  # each quarter turn of the heading is one turn of the square
    # the perception's local map turns the same way: the map and its values stay aligned
    from kgnav.envs.completion import CompletionCategories
    from kgnav.systems.hspnav.perception import HSPNavPerception, hspnav_knowledge

    categories = CompletionCategories.from_houses(env.tasks, range(2), k=40)
    relations, encoding = hspnav_knowledge()
    seen = HSPNavPerception(
        categories, env.vocabulary.labels, m, relations=relations, encoding=encoding, camera=env.camera, gsp=False
    )
    obs, _ = env.reset(seed=1, options={"episode": 1})
    for _ in range(8):  # the 1.6 m around the robot seen from a few places
        seen.observe(obs)
        obs, *_ = env.step(int(np.argmax(np.delete(subgoal_values(env), env.stop_action))))
    seen.observe(obs)
    assert seen.map is not None
    pose = tuple(float(v) for v in obs["pose"])
    crop = seen._local(seen.map.crop(pose, 2 * m))
    assert (crop != seen.k).mean() > 0.1  # some of it observed
    for quarter, k in matched:
        turned_pose = (pose[0], pose[1], pose[2] + quarter * math.pi / 2)
        assert np.array_equal(seen._local(seen.map.crop(turned_pose, 2 * m)), dihedral(crop, values, k)[0])
    assert np.array_equal(dihedral(local, values, 4)[0], local[:, ::-1])  # k >= 4: mirrored first


def test_augment_needs_the_teacher_and_the_gsp_free_network() -> None:
    with pytest.raises(ConfigError, match="augment"):
        HSPNavRun(model=HSPNavConfig(gsp=True), teacher=10, augment=True)
    with pytest.raises(ConfigError, match="augment"):
        HSPNavRun(model=HSPNavConfig(gsp=False), augment=True)
    HSPNavRun(model=HSPNavConfig(gsp=False), teacher=10, augment=True)


def test_the_transition_that_ends_an_episode_is_stored_terminal_with_its_full_reward() -> None:
    """Eq. 2's +10 reaches the TD targets: each stop is a terminal transition of the replay (issue 40, defect 1).

    The teacher walks four episodes whose goal is about a metre away, so that stops happen; every episode
    that ended with a stop has its stop in the replay, terminal, with the reward the env paid.
    """
    from kgnav.systems.hspnav.learner import HSPNavLearner

    run = HSPNavRun(
        model=HSPNavConfig(map_size=32, dim=16, gsp=False, map_blocks=0),
        envs=4,
        episodes=300,
        warmup=1000,
        batch=32,
        replay=2000,
        max_steps=16,
        category_houses=4,
        gt_semantics=True,
        subset=(133, 66, 216, 141),
        teacher=16,
    )
    torch.manual_seed(0)
    learner = HSPNavLearner(run, "cpu", 16, 0)  # collecting only (warm-up): no update needed
    for i in range(16):
        learner.update(i, learner.phase(i, 16))
    assert len(learner.finished) < learner.finished.maxlen  # type: ignore[operator]
    successes = [ret for ret, success in learner.finished if success]
    terminal = [t for t in learner.buffer if t[4] == 1.0]
    assert successes, "the teacher should reach a goal a metre away"
    assert all(t[0].goal_seen and t[1] == centre_pixel(32) for t in terminal)  # the stop check's stops
    paid = sorted(t[2] for t in terminal if t[2] > 5)  # eq. 2's success reward (+10, less the step cost)
    assert len(paid) == len(successes) and min(paid) > 9.0


def test_a_move_into_a_state_where_the_stop_check_fires_bootstraps_on_the_stop() -> None:
    m = 4  # the centre pixel is 10
    online_next = torch.zeros(2, 16)
    online_next[:, 3] = 5.0  # the best move in s'
    target_next = torch.arange(32, dtype=torch.float32).reshape(2, 16)
    calls = iter([torch.ones(2, 16, requires_grad=True), online_next])

    class Online(nn.Module):
        def forward(self, **_: torch.Tensor) -> torch.Tensor:
            return next(calls)

    _, y = double_dqn_loss(
        Online(),
        _Fixed(target_next),
        {},
        torch.tensor([0, 1]),
        torch.tensor([0.0, 0.0]),
        {},
        torch.tensor([0.0, 0.0]),
        GAMMA,
        m,
        torch.tensor([True, False]),
    )
    assert math.isclose(float(y[0]), GAMMA * 10.0, rel_tol=1e-6)  # the stop (centre) valued by the target net
    assert math.isclose(float(y[1]), GAMMA * (16 + 3.0), rel_tol=1e-6)  # the best move otherwise


def test_a_run_with_map_completion_completes_the_local_map_in_training_and_in_the_agent(tmp_path: Path) -> None:
    """``kgnav train hspnav --completion SMCN_RUN``: the SMCN fills the local map's unknown cells (Sec. III-B)."""
    from kgnav.systems.hspnav.agent import HSPNavPlanner
    from kgnav.systems.hspnav.learner import HSPNavLearner
    from kgnav.systems.smcn.learner import SMCNRun, train_smcn
    from kgnav.systems.smcn.model import SMCNConfig

    smcn = SMCNRun(model=SMCNConfig(width=8, blocks=1), train_houses=2, walks=1, steps=6, batch=4, category_houses=2)
    train_smcn(smcn, tmp_path / "smcn", iterations=2, quiet=True)
    plain = HSPNavLearner(_tiny(32), "cpu", 4, 0)
    completed = HSPNavLearner(_tiny(32, completion=str(tmp_path / "smcn")), "cpu", 4, 0)
    assert plain.perception[0].completion is None and completed.perception[0].completion is not None
    unknown = plain.categories.unknown
    seen = [learner._reset(0) for learner in (plain, completed)]
    assert (seen[1].local == unknown).sum() < (seen[0].local == unknown).sum()  # filled in beyond the view
    train_hspnav(_tiny(32, completion=str(tmp_path / "smcn")), tmp_path / "hsp", iterations=3, quiet=True)
    assert HSPNavPlanner(tmp_path / "hsp").completion is not None
    other = SMCNRun(model=SMCNConfig(width=8, blocks=1), train_houses=3, walks=1, steps=6, batch=4, category_houses=3)
    train_smcn(other, tmp_path / "other", iterations=1, quiet=True)
    with pytest.raises(ConfigError, match="categories"):
        HSPNavLearner(_tiny(32, completion=str(tmp_path / "other")), "cpu", 4, 0)
