"""SF-ODNav's all-pairs evaluation, vectorised: every (start, goal) pair of a grid world at once.

A goal-conditioned greedy policy is a table ``actions[g, s]`` (for SF-ODNav, argmax_a ψ(s, a)ᵀ ψ(g, stay),
eq. 10, from precomputed ψ: :func:`greedy_actions`). :func:`roll_all` moves every start towards every
goal in lock-step under the environment's rules (SF-ODNav Sec. IV-A): only "stay" ends a run, successful
when within 3 cells of the goal in x and in y; an invalid forward move ends it as a failure; a run that
has not stayed by ``max_steps`` times out. OSR is the share of successful pairs (start ≠ goal); PR the
mean over successes of the moves taken (the final "stay" is no move) over the A* optimum, the fewest
actions from start to goal state (Sec. IV-B). Our reading: the optimum is to the goal state itself, so a
run that stays within 3 cells before reaching it can score a PR below 1.

Examples:
    >>> from kgnav.graph.grid import GridWorld, STAY
    >>> world = GridWorld([2, 2])
    >>> always_stay = np.full((world.num_states, world.num_states), STAY, np.int8)
    >>> result = roll_all(world, always_stay, max_steps=10)
    >>> result.summary(world)["osr"]  # everyone stays at once: success where the start is within 3 cells
    1.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from kgnav.graph.grid import STAY, GridWorld
from kgnav.metrics import GRID_SUCCESS_CELLS

__all__ = [
    "AllPairs",
    "bound_rows",
    "exact_row",
    "exact_successor_features",
    "far_osr",
    "greedy_actions",
    "locality",
    "roll_all",
]

SUCCESS, STAYED_FAR, INVALID, TIMEOUT = 0, 1, 2, 3
"""Outcome codes of a run."""


@dataclass
class AllPairs:
    """Outcomes of every (goal, start) run.

    Attributes:
        outcome: ``(G, S)`` codes: 0 success, 1 stayed too far, 2 invalid move, 3 timed out.
        moves: ``(G, S)`` moves before the run ended (the "stay" not counted).
        goals: ``(G,)`` goal states (rows).
    """

    outcome: NDArray[np.int8]
    moves: NDArray[np.int16]
    goals: NDArray[np.int64]

    def summary(self, world: GridWorld) -> dict[str, float]:
        """OSR, PR (against ``world.step_distances``), timeout and invalid rates over pairs with start ≠ goal."""
        s = self.outcome.shape[1]
        real = np.ones(self.outcome.shape, bool)
        real[np.arange(len(self.goals)), self.goals] = False  # start == goal is no task
        ok = (self.outcome == SUCCESS) & real
        optimal = world.step_distances[:, self.goals].T  # (G, S): fewest actions start -> goal
        ratio = self.moves[ok] / np.maximum(optimal[ok], 1)
        pairs = int(real.sum())
        return {
            "osr": float(ok.sum() / pairs),
            "pr": float(ratio.mean()) if ratio.size else float("nan"),
            "timeout": float(((self.outcome == TIMEOUT) & real).sum() / pairs),
            "invalid": float(((self.outcome == INVALID) & real).sum() / pairs),
            "pairs": float(pairs),
            "starts": float(s),
        }


def greedy_actions(
    psi: torch.Tensor, goals: NDArray[np.int64] | None = None, chunk: int = 256, valid: torch.Tensor | None = None
) -> NDArray[np.int8]:
    """``actions[g, s] = argmax_a ψ(s, a)ᵀ ψ(g, stay)`` for every goal (SF-ODNav eq. 10), in goal chunks.

    Args:
        psi: ``(S, A, D)`` successor features of every state and action.
        goals: Goal states (all states by default).
        chunk: Goals per matrix product (memory: ``chunk × S × A`` floats).
        valid: ``(S, A)`` actions the policy may choose (all by default; a learned policy is evaluated as
            it is, invalid moves included).
    """
    s, a, d = psi.shape
    goals = np.arange(s) if goals is None else np.asarray(goals, np.int64)
    flat = psi.reshape(s * a, d)
    out = np.empty((len(goals), s), np.int8)
    with torch.no_grad():
        for k in range(0, len(goals), chunk):
            g = torch.as_tensor(goals[k : k + chunk], device=psi.device)
            q = (flat @ psi[g, STAY].T).T.reshape(len(g), s, a)  # (G, S, A)
            if valid is not None:
                q = q.masked_fill(~valid[None], float("-inf"))
            out[k : k + chunk] = q.argmax(dim=2).to(torch.int8).cpu().numpy()
    return out


def roll_all(
    world: GridWorld, actions: NDArray[np.int8], goals: NDArray[np.int64] | None = None, max_steps: int = 100
) -> AllPairs:
    """Run every start towards every goal under ``actions[g, s]`` (see the module docstring)."""
    g_count, s = actions.shape
    goals = np.arange(g_count) if goals is None else np.asarray(goals, np.int64)
    table = world.transitions
    cells = world.cells[np.arange(s) // 4]
    goal_cells = cells[goals]
    outcome = np.full((g_count, s), TIMEOUT, np.int8)
    moves = np.zeros((g_count, s), np.int16)
    row, start = np.divmod(np.arange(g_count * s, dtype=np.int64), s)  # the running pairs, flat
    state = start.copy()
    for _ in range(max_steps):
        if not row.size:
            break
        a = actions[row, state]
        stay = a == STAY
        if stay.any():
            r, st = row[stay], state[stay]
            near = (np.abs(cells[st] - goal_cells[r]) <= GRID_SUCCESS_CELLS).all(axis=1)
            outcome[r, start[stay]] = np.where(near, SUCCESS, STAYED_FAR)
        nxt = table[state, a.astype(np.int64)]
        bad = (nxt < 0) & ~stay
        outcome[row[bad], start[bad]] = INVALID
        go = ~stay & ~bad
        row, start, state = row[go], start[go], nxt[go]
        moves[row, start] += 1
    return AllPairs(outcome, moves, goals)


def exact_successor_features(world: GridWorld, phi: NDArray[np.float64], gamma: float) -> torch.Tensor:
    """The exact ψ(s, a) under π̄ for features ``phi`` (:func:`kgnav.systems.sfodnav.successor.closed_form`).

    Invalid actions get ψ = 0; :func:`bound_rows` masks them out of the greedy choice.
    """
    from kgnav.systems.sfodnav.successor import closed_form

    psi = closed_form(world.transitions, phi, gamma)
    psi = np.where(np.isnan(psi), 0.0, psi)
    return torch.from_numpy(psi)


def locality(world: GridWorld, features: NDArray[np.floating] | torch.Tensor, k: int = 10) -> float:
    """The share of each state's ``k`` nearest neighbours in feature space (Euclidean) within 3 cells of it.

    How place-discriminative features are: 1 when look-alikes are always nearby, ``~0.07`` on environment 1
    by chance (the share of other states within 3 cells in x and in y).

    Examples:
        >>> from kgnav.graph.grid import GridWorld
        >>> world = GridWorld([8] * 8)
        >>> cells = world.cells[np.arange(world.num_states) // 4].astype(float)
        >>> locality(world, cells)  # the cell itself: every neighbour is nearby
        1.0
    """
    x = torch.as_tensor(np.asarray(features), dtype=torch.float32).reshape(world.num_states, -1)
    d = torch.cdist(x, x).fill_diagonal_(float("inf"))
    near = d.topk(k, largest=False).indices.numpy()
    cells = world.cells[np.arange(world.num_states) // 4]
    return float((np.abs(cells[near] - cells[:, None]) <= GRID_SUCCESS_CELLS).all(-1).mean())


def far_osr(world: GridWorld, result: AllPairs) -> float:
    """OSR over the pairs whose start is more than 3 cells from the goal (where staying at once fails)."""
    cells = world.cells[np.arange(result.outcome.shape[1]) // 4]
    far = ~(np.abs(cells[None, :] - cells[result.goals][:, None]) <= GRID_SUCCESS_CELLS).all(-1)
    return float(((result.outcome == SUCCESS) & far).sum() / max(int(far.sum()), 1))


def exact_row(world: GridWorld, phi: NDArray[np.floating], gamma: float, max_steps: int = 100) -> dict[str, float]:
    """The greedy policy on exact ψ of features ``phi``, invalid moves masked.

    Returns its summary, with ``osr_far`` (:func:`far_osr`) and φ's ``locality`` (:func:`locality`).
    """
    psi = exact_successor_features(world, np.asarray(phi, np.float64), gamma).float()
    result = roll_all(world, greedy_actions(psi, valid=torch.from_numpy(world.valid)), max_steps=max_steps)
    return result.summary(world) | {"osr_far": far_osr(world, result), "locality": locality(world, phi)}


def bound_rows(
    world: GridWorld, images: NDArray[np.uint8], gamma: float = 0.95, max_steps: int = 100
) -> dict[str, dict[str, float]]:
    """Table I's floor and ceiling: exact successor features on raw pixels and on one-hot states.

    One-hot φ makes every state distinct (the best any encoder can do for this policy); raw pixels are
    what an encoder starts from, as they are and centred (the mean image removed: on uncentred pixels the
    common brightness swamps the goal's term). All use the exact ψ, so the rows measure the features, not
    learning. Each row has ``osr_far`` (:func:`far_osr`) and ``locality`` (:func:`locality`).
    """
    raw = images.reshape(len(images), -1).astype(np.float64) / 255.0
    features = {"one-hot": np.eye(world.num_states), "raw pixels": raw, "centred pixels": raw - raw.mean(0)}
    return {name: exact_row(world, phi, gamma, max_steps) for name, phi in features.items()}
