"""The objectnav teacher: privileged signals from the episode's geodesic distance field.

Two signals, both read by the ``teacher`` wrapper (:mod:`kgnav.envs.wrappers`), never by agents:

- :func:`objectnav_teacher_action`, the discrete layout's geodesic descent;
- :func:`subgoal_values`, in the subgoal layout the oracle's action value of every local-map pixel, and
  :func:`subgoal_teacher_action`, its best pixel. A Q-map regressed on these values is HSPNav's Q-network
  started from a privileged teacher (``kgnav train hspnav --teacher N``), the counterpart of the authors'
  ``train_agent.py --Q_pretrained``, which fine-tunes an already trained Q-network.

Examples:
    >>> from kgnav.envs.objectnav import make_objectnav
    >>> env = make_objectnav(episodes=1, actions="subgoal", local_map=16)
    >>> _ = env.reset(seed=0, options={"episode": 0})
    >>> q = subgoal_values(env)
    >>> q.shape, int(q.argmax()) == subgoal_teacher_action(env) or env._distance() == 0.0
    ((256,), True)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError
from kgnav.graph.semantic_map import pixel_offset

from .camera import Raster
from .objectnav import FORWARD, LEFT, MOVE, RIGHT, STOP, SUBGOAL_STEP, TURN, ObjectNavEnv

__all__ = ["ORACLE_GAMMA", "objectnav_teacher_action", "oracle_return", "subgoal_teacher_action", "subgoal_values"]

ORACLE_GAMMA = 0.99
"""HSPNav Sec. IV-A: the discount factor γ = 0.99 the oracle's values are discounted with."""


def objectnav_teacher_action(env: ObjectNavEnv, lookahead: int = 8) -> int:
    """The geodesic teacher: stop where stopping succeeds; otherwise descend the geodesic distance.

    In the goal region it turns until an instance is in view, then stops. Elsewhere it tries the 12
    headings 30° apart and takes the one whose forward move (as far as it gets, at least half a step)
    ends nearest the goal: forward when that is the current heading, else a 30° turn towards it. Where no
    move gets nearer (a corner of the free space), it turns towards a waypoint ``lookahead`` cells down
    the distance field's steepest descent.
    """
    if env.episode is None or env.raster is None:
        raise ConfigError("teacher", "no episode", fix="reset the environment first")
    x, y, theta = env.pose
    if env._distance() == 0.0:
        return STOP if env._succeeds({"semantic": env.last_semantic}) else LEFT  # the last frame, not a re-render
    field = env.episode.field
    best, best_k = env._distance(), -1
    for k in range(12):
        phi = theta + k * TURN
        reach = env.advance(x, y, phi)
        if reach < FORWARD / 2:
            continue
        cell = env._cell(x + math.cos(phi) * reach, y + math.sin(phi) * reach)
        d = float(field[cell]) if cell is not None else math.inf
        if d < best - 1e-6:
            best, best_k = d, k
    if best_k == 0:
        return MOVE
    if best_k > 0:
        return LEFT if best_k <= 6 else RIGHT
    cell = env._cell(x, y)
    if cell is None:
        return LEFT
    row, col = cell
    for _ in range(lookahead):
        window = field[max(0, row - 1) : row + 2, max(0, col - 1) : col + 2]
        i, j = np.unravel_index(int(np.argmin(window)), window.shape)
        nr, nc = max(0, row - 1) + int(i), max(0, col - 1) + int(j)
        if field[nr, nc] >= field[row, col]:
            break
        row, col = nr, nc
    r = env.raster.raster
    wx, wy = r.origin[0] + (col + 0.5) * r.resolution, r.origin[1] + (row + 0.5) * r.resolution
    off = (math.atan2(wy - y, wx - x) - theta + math.pi) % (2 * math.pi) - math.pi
    if abs(off) <= TURN / 2 and env.advance(x, y, theta) >= FORWARD / 2:
        return MOVE  # facing the waypoint: step even if this one step gains nothing
    return LEFT if off >= 0 else RIGHT


def oracle_return(distance: NDArray[np.float64], env: ObjectNavEnv, gamma: float = ORACLE_GAMMA) -> NDArray[np.float64]:
    """The discounted eq. 2 return of an oracle ``distance`` metres (geodesic) from the goal region.

    Our model of the oracle: it walks the geodesic in k = ⌈d / r⌉ sub-goal steps of r = 0.25 m (eq. 6), each
    earning R_p + d / k, then stops with the goal in view (R_p + R_succ):

        V(d) = (d / k + R_p) (1 − γ^k) / (1 − γ) + γ^k (R_p + R_succ),   V(0) = R_p + R_succ.

    It ignores the turns and detours a real path needs near walls, so it is an upper bound on reachable
    returns; what matters for a Q-map is that it ranks sub-goals by where they lead.
    """
    c = env.reward_cfg
    d = np.asarray(distance, np.float64)
    k = np.maximum(1.0, np.ceil(d / SUBGOAL_STEP - 1e-9))
    walk = (d / k + c.time_penalty) * (1.0 - gamma**k) / (1.0 - gamma)
    stop = c.time_penalty + c.success_reward
    return np.where(d > 0.0, walk + gamma**k * stop, stop)


def _at(grid: NDArray[Any], r: Raster, x: NDArray[np.float64], y: NDArray[np.float64], outside: Any) -> NDArray[Any]:
    """``grid`` (a layer of raster ``r``: its shape) at world points ``(x, y)``, else ``outside``."""
    rows, cols, inside = r.cells(x, y)
    out: NDArray[Any] = np.where(inside, grid[rows, cols], outside)
    return out


def _pixel_moves(env: ObjectNavEnv) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Every sub-goal pixel's world direction β (eq. 5), how far its move gets, and the distance after it.

    Vectorised :meth:`ObjectNavEnv.advance` along each pixel's β, sampled as the env samples it (every half
    raster cell, the move cut at the first occupied sample).
    """
    assert env.episode is not None and env.raster is not None
    m = env.local_map
    x, y, theta = env.pose
    ahead, right = pixel_offset(*np.divmod(np.arange(m * m), m), m)
    c, s = math.cos(theta), math.sin(theta)
    beta = np.arctan2(ahead * s - right * c, ahead * c + right * s)
    r = env.raster.raster
    steps = max(1, math.ceil(SUBGOAL_STEP / (r.resolution / 2)))
    frac = SUBGOAL_STEP * np.arange(1, steps + 1) / steps
    free = _at(env.raster.free, r, x + np.cos(beta)[:, None] * frac, y + np.sin(beta)[:, None] * frac, False)
    moved = SUBGOAL_STEP * np.cumprod(free, axis=1).sum(axis=1) / steps  # samples before the first occupied one
    after = _at(env.episode.field, r, x + np.cos(beta) * moved, y + np.sin(beta) * moved, np.inf)
    return beta, moved, after.astype(np.float64)


def subgoal_values(env: ObjectNavEnv, gamma: float = ORACLE_GAMMA) -> NDArray[np.float32]:
    """The oracle's action value of every sub-goal of the subgoal layout, ``(M · M,)``, row-major.

    Q(s, a) = r(s, a) + γ V(d(s')) (HSPNav eq. 1's target with the oracle's return :func:`oracle_return` for
    the max): r is eq. 2 for the move the env would make (R_p, the geodesic decrease, R_c for a move cut
    below 0.125 m), s' where the move ends. The centre pixel is stop: R_p + R_succ where stopping succeeds
    now, else R_p and the episode ends. A move that would leave the map (never, inside a house) is worth
    R_p + R_c.
    """
    if env.episode is None or env.raster is None:
        raise ConfigError("teacher", "no episode", fix="reset the environment first")
    if env.actions != "subgoal":
        raise ConfigError("actions", env.actions, fix="sub-goal values are for the subgoal layout (actions='subgoal')")
    c = env.reward_cfg
    here = env._distance()
    _, moved, after = _pixel_moves(env)
    finite = np.isfinite(after)
    reward = c.time_penalty + (here - np.where(finite, after, here))
    reward = reward + np.where(moved < c.collision_step, c.collision_penalty, 0.0)
    values = reward + gamma * np.where(finite, oracle_return(np.where(finite, after, 0.0), env, gamma), 0.0)
    succeeds = here == 0.0 and env._succeeds({"semantic": env.last_semantic})
    values[env.stop_action] = c.time_penalty + (c.success_reward if succeeds else 0.0)
    return values.astype(np.float32)


def subgoal_teacher_action(env: ObjectNavEnv, values: NDArray[np.float32] | None = None) -> int:
    """The subgoal layout's teacher: the pixel of the highest :func:`subgoal_values`.

    Where stopping succeeds, stop. In the goal region without the goal in view, the unblocked pixel nearest
    the direction of the nearest goal cell (in this layout the robot turns by moving).
    """
    if env.episode is None or env.raster is None:
        raise ConfigError("teacher", "no episode", fix="reset the environment first")
    values = subgoal_values(env) if values is None else values
    if env._distance() > 0.0:
        moves = values.copy()
        moves[env.stop_action] = -np.inf
        return int(moves.argmax())
    if env._succeeds({"semantic": env.last_semantic}):
        return int(env.stop_action)
    r = env.raster.raster
    x, y, _ = env.pose
    cells = np.argwhere(env.episode.target)
    cx = r.origin[0] + (cells[:, 1] + 0.5) * r.resolution
    cy = r.origin[1] + (cells[:, 0] + 0.5) * r.resolution
    k = int(np.argmin(np.hypot(cx - x, cy - y)))
    toward = math.atan2(cy[k] - y, cx[k] - x)
    beta, moved, _ = _pixel_moves(env)
    off = np.abs((beta - toward + math.pi) % (2 * math.pi) - math.pi)
    off[moved < env.reward_cfg.collision_step] += 2 * math.pi  # blocked pixels last
    off[env.stop_action] = np.inf
    return int(off.argmin())
