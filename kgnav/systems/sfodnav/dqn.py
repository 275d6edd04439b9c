"""SF-ODNav Table I's DQN baseline: a Q-network fine-tuned per goal with the sparse reward (Mnih et al.).

For each goal of a fixed sample, a fresh Q-network on the frozen encoder's φ (the same features SF-ODNav's
successor features read) learns Q(s, ·) from replayed transitions of the uniform random policy with
one-step targets against a target network. The reward is the grid world's (SF-ODNav
Sec. III-C): −0.04 per step, and choosing "stay" ends the episode — +1 instead where it succeeds (within
3 cells of the goal in x and y), the step's −0.04 elsewhere. Our reading: the paper's "+1 for
reaching the goal" is paid for ending the task there, which is what its evaluation counts as success.
Invalid actions are never replayed (the trajectories redraw them), as for the successor features.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn
from tqdm.auto import tqdm

from kgnav.envs.rewards import SFODNAV_GOAL_REWARD, SFODNAV_STEP_REWARD
from kgnav.errors import ConfigError
from kgnav.graph.grid import STAY, GridWorld
from kgnav.metrics import GRID_SUCCESS_CELLS

__all__ = ["DQNConfig", "train_goal_dqn"]


@dataclass(frozen=True)
class DQNConfig:
    """The per-goal DQN's budget and numbers (CPU defaults).

    Attributes:
        iterations: Updates per goal.
        batch: Transitions per update.
        gamma: Discount.
        target_every: Updates between target-network copies.
        hidden: Hidden width of the Q-network.
        lr: Adam's learning rate.
    """

    iterations: int = 400
    batch: int = 256
    gamma: float = 0.95
    target_every: int = 50
    hidden: int = 256
    lr: float = 1e-3

    def __post_init__(self) -> None:
        if not 0.0 < self.gamma < 1.0:
            raise ConfigError("gamma", self.gamma, fix="a discount in (0, 1)")
        if self.iterations < 1 or self.batch < 1 or self.target_every < 1:
            raise ConfigError(
                "iterations/batch/target_every", (self.iterations, self.batch, self.target_every), fix="1 or more each"
            )


def train_goal_dqn(
    world: GridWorld,
    phi: Tensor,
    goals: NDArray[np.int64],
    cfg: DQNConfig | None = None,
    seed: int = 0,
    quiet: bool = True,
    phi_eval: Tensor | None = None,
) -> NDArray[np.int8]:
    """Train one Q-network per goal; returns its greedy actions ``(len(goals), S)`` for :func:`roll_all`.

    Args:
        world: The grid world.
        phi: ``(S, D)`` features of every state (frozen; the training renders).
        phi_eval: Features the greedy actions are computed from (held-out renders; default ``phi``).
        goals: The goal sample.
        cfg: Budget and numbers.
        seed: Seeds the networks and the replay draws.
        quiet: No progress bar.
    """
    cfg = cfg or DQNConfig()
    table = torch.as_tensor(world.transitions)
    valid = table >= 0
    cells = torch.as_tensor(world.cells[np.arange(world.num_states) // 4])
    pairs = torch.nonzero(valid)  # every (state, valid action): the random policy's support
    gen = torch.Generator().manual_seed(seed)
    out = np.empty((len(goals), world.num_states), np.int8)
    for k, g in enumerate(tqdm(goals.tolist(), disable=quiet, desc="dqn goals", unit="goal")):
        torch.manual_seed(seed * 100_003 + k)
        near = (cells - cells[g]).abs().le(GRID_SUCCESS_CELLS).all(1)  # where "stay" succeeds
        q = nn.Sequential(nn.Linear(phi.shape[1], cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, 4))
        target = copy.deepcopy(q).requires_grad_(False)
        opt = torch.optim.Adam(q.parameters(), lr=cfg.lr)
        for it in range(cfg.iterations):
            if it % cfg.target_every == 0:
                target.load_state_dict(q.state_dict())
            draw = pairs[torch.randint(len(pairs), (cfg.batch,), generator=gen)]
            s, a = draw[:, 0], draw[:, 1]
            nxt = table[s, a]
            ends = a == STAY
            reward = torch.where(ends & near[s], SFODNAV_GOAL_REWARD, SFODNAV_STEP_REWARD)
            with torch.no_grad():
                best = target(phi[nxt]).masked_fill(~valid[nxt], float("-inf")).max(1).values
                y = reward + cfg.gamma * torch.where(ends, torch.zeros_like(best), best)
            loss = F.smooth_l1_loss(q(phi[s]).gather(1, a[:, None]).squeeze(1), y)
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
        with torch.no_grad():
            out[k] = q(phi if phi_eval is None else phi_eval).argmax(1).to(torch.int8).numpy()
    return out
