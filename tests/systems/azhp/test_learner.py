"""AZHP training and the agent: losses fall, it beats random on houses, SSM switching, zone growth, seeds, resume."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from kgnav.envs import TeacherSignals, make
from kgnav.eval.runner import RunSpec, run
from kgnav.systems.azhp.agent import AZHPAgent
from kgnav.systems.azhp.learner import TrainSpec, train_azhp
from kgnav.systems.azhp.model import AZHPConfig, AZHPModel, load_model

SMALL = {"dim": 32, "width": 16, "heads": 4, "layers": 1, "batch": 4}
HOUSE = TrainSpec(env="house", env_kwargs={"seed": 0, "episodes": 40, "per_house": 10}, iterations=4, minutes=10)


def test_seeded_runs_repeat_exactly(tmp_path: Path) -> None:
    cfg = AZHPConfig(variant="full", **SMALL)
    train_azhp(cfg, HOUSE, tmp_path / "a", quiet=True)
    train_azhp(cfg, HOUSE, tmp_path / "b", quiet=True)
    a, b = load_model(tmp_path / "a"), load_model(tmp_path / "b")
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
    la, lb = pd.read_csv(tmp_path / "a" / "log.csv"), pd.read_csv(tmp_path / "b" / "log.csv")
    assert la.drop(columns="elapsed_s").equals(lb.drop(columns="elapsed_s"))


def test_resume_continues_where_it_stopped(tmp_path: Path) -> None:
    cfg = AZHPConfig(variant="ssm", aux_fraction=0.5, **SMALL)
    straight = TrainSpec(env="house", env_kwargs=HOUSE.env_kwargs, iterations=4, minutes=10)
    train_azhp(cfg, straight, tmp_path / "straight", quiet=True)
    half = TrainSpec(env="house", env_kwargs=HOUSE.env_kwargs, iterations=4, minutes=10, pause_at=2)
    assert train_azhp(cfg, half, tmp_path / "resumed", quiet=True)["iterations"] == 2
    summary = train_azhp(cfg, straight, tmp_path / "resumed", quiet=True)  # picks the checkpoint up
    assert summary["iterations"] == 4 and summary["episodes"] == 16
    log = pd.read_csv(tmp_path / "resumed" / "log.csv")
    assert log["iteration"].tolist() == [1, 2, 3, 4] and set(log["phase"]) == {"aux+il", "rl+il"}
    straight_log = pd.read_csv(tmp_path / "straight" / "log.csv")
    assert log.drop(columns="elapsed_s").equals(straight_log.drop(columns="elapsed_s"))  # the same run exactly
    a, b = load_model(tmp_path / "straight"), load_model(tmp_path / "resumed")
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
    with pytest.raises(Exception, match="config"):
        train_azhp(AZHPConfig(variant="full", **SMALL), straight, tmp_path / "resumed", quiet=True)


def test_training_lowers_the_loss_and_beats_random(tmp_path: Path) -> None:
    """A short run on one house: the imitation loss falls and the agent finds more than random search."""
    cfg = AZHPConfig(variant="full", aux_fraction=1.0, lr=1e-3, **SMALL)
    house = {"seed": 0, "episodes": 240, "per_house": 240}
    train_azhp(cfg, TrainSpec(env="house", env_kwargs=house, iterations=40, minutes=10), tmp_path / "run", quiet=True)
    log = pd.read_csv(tmp_path / "run" / "log.csv")
    assert log["nav"].iloc[-8:].mean() < log["nav"].iloc[:8].mean()
    ev = {**house, "max_steps": 15}
    azhp = run(RunSpec("house", "azhp", ev, {"checkpoint": str(tmp_path / "run")}, seed=1), episodes=range(200, 240))
    rand = run(RunSpec("house", "random", ev, seed=1), episodes=range(200, 240))
    assert azhp.summary["sr"] > rand.summary["sr"] + 0.05


def _agent(variant: str, **kw: object) -> tuple[AZHPAgent, object]:
    torch.manual_seed(0)
    env = TeacherSignals(make("house", seed=0, episodes=4, max_steps=15))
    model = AZHPModel(AZHPConfig(variant=variant, **{**SMALL, **kw}))  # type: ignore[arg-type]
    return AZHPAgent(model, env.unwrapped.vocabulary), env  # type: ignore[attr-defined]


def _walk(agent: AZHPAgent, env, steps: int) -> list[int]:  # type: ignore[no-untyped-def]
    obs, info = env.reset(seed=0, options={"episode": 1})
    agent.reset(info["task"], obs)
    partitions = []
    with torch.no_grad():
        for _ in range(steps):
            (action,), _ = agent.act([obs], [info])
            partitions.append(len(agent.episode().zones_history))
            if agent.episode().task.is_stop(action):
                break
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    return partitions


def test_ssm_threshold_decides_switching() -> None:
    always, env = _agent("ssm", thr_s=0.0, move_to_centre=False)
    counts = _walk(always, env, 6)
    assert counts == list(range(1, len(counts) + 1))  # re-partition at every step
    never, env = _agent("ssm", thr_s=1.0, move_to_centre=False)
    counts = _walk(never, env, 6)
    assert counts[0] == 1 and len(set(counts)) <= 2  # only the first partition (and an exhausted zone)
    fixed, env = _agent("heuristic", switch_every=3, move_to_centre=False)
    counts = _walk(fixed, env, 7)
    assert counts[:7] == [1, 1, 1, 2, 2, 2, 3][: len(counts)]


def test_new_nodes_join_the_current_zone() -> None:
    agent, env = _agent("ssm", thr_s=1.0, move_to_centre=False)
    obs, info = env.reset(seed=0, options={"episode": 2})
    agent.reset(info["task"], obs)
    with torch.no_grad():
        (action,), _ = agent.act([obs], [info])
        zone_before = set(agent.episode().zone or set())
        obs, _, _, _, info = env.step(action)
        agent.act([obs], [info])
    explored = set(np.flatnonzero(obs["visited"] | obs["frontier"]).tolist())
    new = explored - zone_before
    zone = agent.episode().zone or set()
    assert zone_before <= zone and new <= zone


def test_learning_collects_every_loss() -> None:
    agent, env = _agent("full")
    from kgnav.systems.azhp.losses import auxiliary_losses, imitation_losses

    obs, info = env.reset(seed=0, options={"episode": 0})
    agent.reset(info["task"], obs)
    steps = []
    for _ in range(6):
        (action,), step = agent.act([obs], [info], mode="sample", learn=True, aux=True)
        steps.append(step)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert {"nav", "zp", "zs"} <= set(imitation_losses(steps) | auxiliary_losses(steps))
    assert any(s.value_high for s in steps) and all(s.value.shape == (1,) for s in steps)


def test_zone_and_object_losses_of_rows_of_different_lengths_equal_the_per_row_mean() -> None:
    """L_zs and L_og score rows of different lengths (zones, visible objects; −inf where masked) in one call."""
    from kgnav.systems.azhp.losses import _row_cross_entropy

    torch.manual_seed(0)
    raw = [torch.randn(k, requires_grad=True) for k in (2, 5, 3, 5, 1)]
    labels = [1, 4, 0, 2, 0]
    masked = [r.masked_fill(torch.arange(len(r)) == 3, float("-inf")) for r in raw]  # an object slot empty
    batched = _row_cross_entropy(list(zip(masked, labels, strict=True)))
    batched_grads = torch.autograd.grad(batched, raw, retain_graph=True)
    per_row = torch.stack(
        [torch.nn.functional.cross_entropy(r[None], torch.tensor([t])) for r, t in zip(masked, labels, strict=True)]
    ).mean()
    torch.testing.assert_close(batched, per_row)
    for a, b in zip(batched_grads, torch.autograd.grad(per_row, raw), strict=True):
        torch.testing.assert_close(a, b)
        assert torch.isfinite(a).all()


def test_worker_processes_after_a_checkpoint_was_loaded_here(tmp_path: Path) -> None:
    """Loading a checkpoint starts torch's thread pool; children forked after that hang, so none are forked.

    Checked in a fresh interpreter (this one has trained models already, which hides the hang).
    """
    cfg = AZHPConfig(variant="full", dim=128, width=16, heads=4, layers=1, batch=2)  # tensors big enough to split
    house = {"seed": 0, "episodes": 20, "per_house": 10, "max_steps": 15}
    train_azhp(cfg, TrainSpec(env="house", env_kwargs=house, iterations=1, minutes=10), tmp_path / "run", quiet=True)
    code = (
        "from kgnav.eval.runner import RunSpec, run\n"
        "from kgnav.systems.azhp.model import load_model\n"
        f"load_model({str(tmp_path / 'run')!r})\n"
        f"spec = RunSpec('house', 'azhp', {house!r}, {{'checkpoint': {str(tmp_path / 'run')!r}}}, seed=1)\n"
        "a, b = run(spec, episodes=range(4), workers=2), run(spec, episodes=range(4))\n"
        "print(a.records.equals(b.records))\n"
    )
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180)
    except subprocess.TimeoutExpired:
        pytest.fail("worker processes hung")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"


def test_batched_td_losses_equal_the_per_episode_ones_bit_for_bit() -> None:
    """The batched TD losses (one index per episode) give td_losses' values and gradients exactly."""
    from kgnav.envs.rollout import run_episodes
    from kgnav.envs.vector import NavVectorEnv
    from kgnav.systems.azhp.losses import batch_td_losses, episode_steps, td_losses

    torch.manual_seed(0)
    model = AZHPModel(AZHPConfig(**SMALL))
    venv = NavVectorEnv.make("house", 5, env_kwargs={"seed": 0, "episodes": 20, "max_steps": 12}, wrappers=["teacher"])
    agent = AZHPAgent(model, venv.envs[0].unwrapped.vocabulary)
    traces, _ = run_episodes(
        venv,
        [(i, i) for i in range(5)],
        lambda s, o, i: agent.reset(i["task"], o, s),
        lambda sl, o, inf: agent.act(o, inf, sl, mode="sample", learn=True),
    )
    per_episode = [td_losses(episode_steps(t), t.rewards, 0.9, 0.5) for t in traces]
    batched = batch_td_losses(traces, 0.9, 0.5)
    assert [list(a) for a in per_episode] == [list(b) for b in batched]
    assert any("actor_high" in a for a in per_episode) and len({len(t.decisions) for t in traces}) > 1
    grads = []
    for terms in (per_episode, batched):
        loss = torch.stack([v for t in terms for v in t.values()]).sum()
        model.zero_grad()
        loss.backward(retain_graph=True)
        grads.append([p.grad.clone() if p.grad is not None else None for p in model.parameters()])
        for a, b in zip(per_episode, terms, strict=True):
            assert all(torch.equal(a[k], b[k]) for k in a)
    assert sum(g is not None for g in grads[0]) > 5
    for a, b in zip(*grads, strict=True):
        assert (a is None) == (b is None) and (a is None or torch.equal(a, b))
