"""Trajectories and training pairs on grid worlds, as SF-ODNav generates them (Sec. III-B / III-C).

From every state, a 200-step random walk: each step draws an action uniformly, an invalid one is
drawn again until a valid one comes (so a walk never stalls on a wall). Walks for the encoder's siamese
pairs exclude "stay"; walks for successor-feature learning include it. Siamese pairs: the states of the
first 10 steps from the origin are "achievable" (y = 0), those of the last 10 "unachievable" (y = 1).

The rule is noisy on these worlds: a 200-step random walk often ends near where it began, so many
"unachievable" pairs lie within 10 steps. :func:`pair_noise` measures it with the exact step distances,
and ``siamese_pairs(..., drop_near=10)`` is the checked variant that drops them.

Examples:
    >>> from kgnav.graph.grid import GridWorld
    >>> world = GridWorld([4, 4, 4])
    >>> walks = random_walks(world, steps=30, seed=0)
    >>> walks.shape, bool((walks >= 0).all())
    ((48, 31), True)
    >>> s1, s2, y = siamese_pairs(walks, first=5, last=5)
    >>> len(s1) == len(s2) == len(y) == 48 * 10, int(y.sum())
    (True, 240)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError

from .grid import FORWARD, LEFT, RIGHT, STAY, GridWorld

__all__ = ["WALK_STEPS", "pair_noise", "random_walks", "siamese_pairs"]

WALK_STEPS = 200
"""SF-ODNav Sec. III-B: 200 steps from every state."""
PAIR_STEPS = 10
"""SF-ODNav Sec. III-B: the first 10 steps are achievable, the last 10 unachievable."""

I64 = NDArray[np.int64]


def random_walks(
    world: GridWorld, steps: int = WALK_STEPS, *, stay: bool = False, seed: int = 0, starts: I64 | None = None
) -> I64:
    """One walk from every state (or from ``starts``): ``(len(starts), steps + 1)`` states, origin first.

    Args:
        world: The grid world.
        steps: Actions per walk.
        stay: Whether "stay" is among the actions (SF trajectories: yes; siamese pairs: no).
        seed: Seeds the actions.
        starts: Origins (every state by default).
    """
    if steps < 1:
        raise ConfigError("steps", steps, fix="walk at least one step")
    rng = np.random.default_rng(seed)
    actions = np.array([FORWARD, LEFT, RIGHT] + ([STAY] if stay else []), np.int64)
    origin = np.arange(world.num_states) if starts is None else np.asarray(starts, np.int64)
    out = np.empty((origin.size, steps + 1), np.int64)
    out[:, 0] = origin
    table = world.transitions
    for t in range(steps):
        here = out[:, t]
        nxt = table[here, actions[rng.integers(actions.size, size=here.size)]]
        bad = nxt < 0
        while bad.any():  # an invalid action is drawn again (turns and stay are always valid)
            nxt[bad] = table[here[bad], actions[rng.integers(actions.size, size=int(bad.sum()))]]
            bad = nxt < 0
        out[:, t + 1] = nxt
    return out


def siamese_pairs(
    walks: I64,
    first: int = PAIR_STEPS,
    last: int = PAIR_STEPS,
    *,
    drop_near: int | None = None,
    distances: NDArray[np.float64] | None = None,
) -> tuple[I64, I64, I64]:
    """Siamese pairs ``(s1, s2, y)``: each walk's origin with the states of its first and last steps.

    Args:
        walks: From :func:`random_walks` (origin in column 0).
        first: Steps counted as achievable, y = 0 (10 in the paper).
        last: Final steps counted as unachievable, y = 1 (10 in the paper).
        drop_near: The checked variant: drop "unachievable" pairs that are within this many steps
            (by ``distances``, the world's ``step_distances``).
        distances: Exact step distances between states; needed with ``drop_near``.
    """
    if first < 1 or last < 1 or first + last > walks.shape[1] - 1:
        raise ConfigError("first/last", (first, last), fix=f"1 or more each, together at most {walks.shape[1] - 1}")
    origin = walks[:, 0]
    near, far = walks[:, 1 : first + 1], walks[:, -last:]
    s1 = np.concatenate([np.repeat(origin, first), np.repeat(origin, last)])
    s2 = np.concatenate([near.reshape(-1), far.reshape(-1)])
    y = np.concatenate([np.zeros(near.size, np.int64), np.ones(far.size, np.int64)])
    if drop_near is not None:
        if distances is None:
            raise ConfigError("distances", None, fix="give world.step_distances to drop near 'unachievable' pairs")
        keep = (y == 0) | (distances[s1, s2] > drop_near)
        s1, s2, y = s1[keep], s2[keep], y[keep]
    return s1, s2, y


def pair_noise(s1: I64, s2: I64, y: I64, distances: NDArray[np.float64], within: int = PAIR_STEPS) -> dict[str, float]:
    """How noisy the pair labels are, by the exact step distances.

    Returns the share of "unachievable" pairs within ``within`` steps, of "achievable" ones beyond it,
    and the number of pairs.
    """
    d = distances[s1, s2]
    far, near = y == 1, y == 0
    return {
        "unachievable_within": float(np.mean(d[far] <= within)) if far.any() else float("nan"),
        "achievable_beyond": float(np.mean(d[near] > within)) if near.any() else float("nan"),
        "pairs": float(len(y)),
    }
