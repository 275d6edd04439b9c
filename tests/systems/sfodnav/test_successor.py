"""Successor features: the DSFN trained by TD reaches the closed form on a tiny world with one-hot φ."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kgnav.errors import ConfigError
from kgnav.graph.grid import STAY, GridWorld
from kgnav.graph.grid_walks import random_walks
from kgnav.systems.sfodnav.successor import SuccessorFeatures, closed_form, policy_average, sf_q, sf_targets


def _train_expected_td(world: GridWorld, gamma: float, iterations: int, n_step: int) -> tuple[np.ndarray, np.ndarray]:
    """Full sweeps of eq. (6)/(7) with expectations over π̄, a target network synced every 25 sweeps."""
    torch.manual_seed(0)
    s = world.num_states
    phi = torch.eye(s)
    table = torch.from_numpy(world.transitions)
    valid = table >= 0
    net = SuccessorFeatures(dim=s, hidden=128)
    target = SuccessorFeatures(dim=s, hidden=128)
    target.load_state_dict(net.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    rows, acts = valid.nonzero(as_tuple=True)
    nxt = table[rows, acts]
    # P_π̄ as a matrix, to take the n-step expectation of eq. (7) exactly
    p = torch.zeros(s, s)
    p.index_put_((rows, nxt), torch.ones(len(rows)), accumulate=True)
    p /= valid.sum(1, keepdim=True)
    for it in range(iterations):
        with torch.no_grad():
            later = policy_average(target(phi), valid)  # ψ̂(s, π̄)
            reach = torch.eye(s)[nxt]  # distribution of s_1 after (s, a)
            phis = [phi[rows]]
            for _ in range(n_step - 1):
                phis.append(reach @ phi)
                reach = reach @ p
            goal = sf_targets(torch.stack(phis, 1), reach @ later, gamma)
        loss = ((net(phi)[rows, acts] - goal) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if (it + 1) % 25 == 0:
            target.load_state_dict(net.state_dict())
    with torch.no_grad():
        learned = net(phi).numpy()
    return learned, closed_form(world.transitions, np.eye(s), gamma)


@pytest.mark.parametrize("n_step", [1, 3])
def test_td_reaches_the_closed_form(n_step: int) -> None:
    world = GridWorld([2, 3, 2])
    learned, exact = _train_expected_td(world, gamma=0.5, iterations=1500, n_step=n_step)
    valid = world.transitions >= 0
    assert np.nanmax(np.abs(learned[valid] - exact[valid])) < 1e-2


def test_closed_form_satisfies_the_bellman_equation() -> None:
    world = GridWorld([3, 2])
    rng = np.random.default_rng(0)
    phi = rng.normal(size=(world.num_states, 5))
    gamma = 0.8
    psi = closed_form(world.transitions, phi, gamma)
    valid = world.transitions >= 0
    state_sf = np.nanmean(np.where(valid[..., None], psi, np.nan), axis=1)
    for s in range(world.num_states):
        for a in np.flatnonzero(valid[s]):
            assert np.allclose(psi[s, a], phi[s] + gamma * state_sf[world.transitions[s, a]])
    # "stay" from s: ψ(s, stay) = φ(s) + γ Ψ(s)
    assert np.allclose(psi[:, STAY], phi + gamma * state_sf)


def test_q_is_the_sf_similarity_and_bad_gammas_are_refused() -> None:
    psi = torch.randn(2, 4, 3)
    goal = torch.randn(2, 3)
    assert torch.allclose(sf_q(psi, goal)[1, 2], psi[1, 2] @ goal[1])
    with pytest.raises(ConfigError):
        sf_targets(torch.zeros(1, 1, 3), torch.zeros(1, 3), 1.0)
    with pytest.raises(ConfigError):
        closed_form(np.zeros((1, 4), np.int64), np.eye(1), 0.0)


def test_walks_redraw_invalid_actions_and_follow_the_world() -> None:
    world = GridWorld([3, 1, 3])
    walks = random_walks(world, steps=50, seed=1, stay=True)
    table = world.transitions
    moves = {(int(a), int(b)) for row in walks for a, b in zip(row[:-1], row[1:], strict=True)}
    assert all(b in table[a] for a, b in moves)  # each hop is one valid action
    assert any(a == b for a, b in moves)  # "stay" was drawn
    assert not any(a == b for row in random_walks(world, steps=50, seed=1) for a, b in zip(row[:-1], row[1:]))
