"""AZHP's hierarchy as the authors' code runs it: labels that fire, losses at every step, masking, forcing."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from kgnav.envs import TeacherSignals, make
from kgnav.systems.azhp.agent import IGNORE, AZHPAgent, AZHPStep
from kgnav.systems.azhp.losses import auxiliary_losses, imitation_losses, label_rates
from kgnav.systems.azhp.model import AZHPConfig, AZHPModel

SMALL = {"dim": 32, "width": 16, "heads": 4, "layers": 1, "batch": 4}


def _setup(variant: str = "full", episode: int = 1, **kw: Any) -> tuple[AZHPAgent, Any, Any, dict[str, Any]]:
    torch.manual_seed(0)
    env = TeacherSignals(make("house", seed=0, episodes=6, max_steps=15))
    agent = AZHPAgent(AZHPModel(AZHPConfig(variant=variant, **{**SMALL, **kw})), env.unwrapped.vocabulary)
    obs, info = env.reset(seed=0, options={"episode": episode})
    agent.reset(info["task"], obs)
    return agent, env, obs, info


def _episode(agent: AZHPAgent, env: Any, obs: Any, info: dict[str, Any], steps: int = 8, **act: Any) -> list[AZHPStep]:
    out = []
    for _ in range(steps):
        (action,), step = agent.act([obs], [info], learn=True, **act)
        out.append(step)
        if agent.episode().task.is_stop(action):
            break
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return out


def test_phi_weights_receive_gradient() -> None:
    agent, env, obs, info = _setup(ratio=1.0)
    steps = _episode(agent, env, obs, info, mode="teacher")
    loss = torch.stack(list((imitation_losses(steps) | auxiliary_losses(steps)).values())).sum()
    loss.backward()  # type: ignore[no-untyped-call]
    szp = agent.model.szp
    for w in (szp.w_1, szp.w_2, szp.w_3):
        assert w.weight.grad is not None and float(w.weight.grad.abs().sum()) > 0


def test_ssm_label_follows_the_authors_rule_and_fires() -> None:
    agent, env, obs, info = _setup("ssm", ratio=1.0)
    steps = _episode(agent, env, obs, info, mode="teacher")
    labels = []
    for step in steps:
        fresh = step.fresh
        predicted = fresh.scores.argmax(1).tolist()
        expected = []
        for j, _ in enumerate(fresh.rows):
            t = int(step.teacher[j])
            several = int(fresh.valid[j].sum()) > 1  # a partition of one zone carries no switch label
            if t != IGNORE and t < fresh.assign.shape[1] and t < step.logits.shape[1] - 1 and several:
                expected.append(float(predicted[j] != int(fresh.assign[j, t])))
        assert [label for _, label in step.ssm] == expected
        labels += expected
    assert labels and np.mean(labels) > 0  # the switch label occurs (it was exactly 0 before)


def test_the_switch_loss_weighs_both_classes_the_same() -> None:
    step = AZHPStep.__new__(AZHPStep)
    step.zp_logp, step.zs = [], []
    logits = torch.zeros(4, requires_grad=True)
    step.ssm = [(logits[k], label) for k, label in enumerate([1.0, 0.0, 0.0, 0.0])]
    loss = auxiliary_losses([step])["ssm"]
    loss.backward()  # type: ignore[no-untyped-call]
    assert logits.grad is not None
    assert float(logits.grad[0]) == pytest.approx(-3 * float(logits.grad[1]))  # one switch row weighs three keeps
    assert float(loss) == pytest.approx(1.5 * 0.6931471805599453, rel=1e-6)  # (3 ln 2 + 3 ln 2) / 4


def test_the_selection_accuracy_counts_arg_max_hits_against_a_uniform_pick() -> None:
    step = AZHPStep.__new__(AZHPStep)
    step.slots, step.zp_logp, step.ssm, step.high = [0, 1], [], [], []
    inf = float("-inf")
    step.zs = [(torch.tensor([0.1, 2.0, inf]), 1), (torch.tensor([3.0, 0.0, 1.0, 0.5]), 2)]  # a hit, a miss
    rates = label_rates([step])
    assert rates["zs_acc"] == 0.5
    assert rates["zs_chance"] == pytest.approx((1 / 2 + 1 / 4) / 2)  # the invalid zone is no choice


def test_zone_losses_at_steps_without_a_switch() -> None:
    agent, env, obs, info = _setup("full", ratio=1.0, thr_s=1.0)
    steps = _episode(agent, env, obs, info, mode="argmax")
    quiet = [s for s in steps if not s.high]  # no high-level decision at this step
    assert quiet, "the zone was never kept"
    assert any(s.zp_logp for s in quiet) and any(s.zs for s in quiet)
    losses = auxiliary_losses(quiet)
    assert float(losses["zp"].detach()) > 0 and float(losses["zs"].detach()) > 0


def test_the_zone_masks_the_logits_and_visited_nodes_are_never_selectable() -> None:
    agent, env, obs, info = _setup("full", ratio=1.0, thr_s=1.0)
    for _ in range(6):
        (action,), step = agent.act([obs], [info], learn=True)
        nodes = np.flatnonzero(obs["visited"] | obs["frontier"])
        ep = agent.episode()
        finite = np.isfinite(step.logits[0, :-1].detach().numpy())
        assert not (finite & obs["visited"][nodes]).any()  # no visited node can be chosen
        assert not (np.isfinite(step.full[0, :-1].detach().numpy()) & obs["visited"][nodes]).any()
        in_zone = ep.zone_mask[nodes] & ~obs["visited"][nodes]
        if in_zone.any():
            assert (finite == in_zone).all()  # the zone restricts the action logits
        t, h = int(step.teacher[0]), int(step.heuristic[0])
        for label in (t, h):
            assert label == len(nodes) or not obs["visited"][nodes[label]]
        if ep.task.is_stop(action):
            break
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break


def test_imitation_selects_the_teachers_zone() -> None:
    agent, env, obs, info = _setup("full", ratio=1.0, thr_s=0.0)  # a new zone at every step
    for _ in range(5):
        (action,), step = agent.act([obs], [info], learn=True, mode="teacher")
        nodes = np.flatnonzero(obs["visited"] | obs["frontier"])
        t = int(step.teacher[0])
        if t < len(nodes):
            assert agent.episode().zone_mask[nodes[t]]  # the teacher's node lies in the selected zone
        if agent.episode().task.is_stop(action):
            break
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break


def test_an_exhausted_zone_switches_at_once() -> None:
    agent, _, obs, info = _setup("ssm", thr_s=1.0)  # the SSM never asks to switch
    with torch.no_grad():
        agent.act([obs], [info])
        ep = agent.episode()
        ep.zone_mask[:] = False  # a zone with nothing left to visit
        ep.zone_mask[int(obs["node"])] = True
        before = ep.stats["partitions"]
        agent.act([obs], [info])
    assert ep.stats["partitions"] == before + 1 and ep.stats["exhausted_switches"] == 1


def test_imitation_re_partitions_when_the_teachers_node_lies_in_another_zone() -> None:
    agent, env, obs, info = _setup("ssm", thr_s=1.0)  # the SSM never asks to switch
    (action,), _ = agent.act([obs], [info], learn=True, mode="teacher")
    obs, _, _, _, info = env.step(action)
    ep = agent.episode()
    nodes = np.flatnonzero(obs["visited"] | obs["frontier"])
    ep.zone_mask[nodes] = True  # the current zone still has nodes to visit ...
    ep.assignment[nodes] = ep.zone_id + 1  # ... but the last partition put every node in another zone
    before = ep.stats["partitions"]
    _, step = agent.act([obs], [info], learn=True, mode="teacher")
    assert int(step.teacher[0]) < len(nodes)  # the teacher moves (a node, not stop)
    assert ep.stats["teacher_switches"] == 1 and ep.stats["partitions"] == before + 1
    ep.zone_mask[nodes] = True
    ep.assignment[nodes] = ep.zone_id + 1
    agent.act([obs], [info], learn=True, mode="sample")  # not imitating (the RL phase): the agent's own choice
    assert ep.stats["teacher_switches"] == 1


def test_imitation_re_partitions_where_the_teacher_crosses_a_zone_boundary() -> None:
    """High-level teacher forcing acts: the teacher's path leaves zones, and each time the zone is re-chosen."""
    switches = 0
    for episode in range(4):
        agent, env, obs, info = _setup("ssm", episode=episode, thr_s=1.0)  # the SSM never asks to switch
        for _ in range(10):
            before = agent.episode().stats["teacher_switches"]
            (action,), step = agent.act([obs], [info], learn=True, mode="teacher")
            ep, t = agent.episode(), int(step.teacher[0])
            nodes = np.flatnonzero(obs["visited"] | obs["frontier"])
            if ep.stats["teacher_switches"] > before:
                switches += 1
                assert t < len(nodes) and ep.zone_mask[nodes[t]]  # the new zone is the teacher's
            if ep.task.is_stop(action):
                break
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    assert switches > 0
