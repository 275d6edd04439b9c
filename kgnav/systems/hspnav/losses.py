"""HSPNav's Q-learning losses: Double DQN over sub-goals (HSPNav eq. 1), teacher Q targets, dihedral augmentation."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from kgnav.errors import ConfigError
from kgnav.systems.hspnav.perception import (
    centre_pixel,
    masked_q,
)

__all__ = ["dihedral", "double_dqn_loss", "teacher_q_loss"]


def double_dqn_loss(
    online: nn.Module,
    target: nn.Module,
    s: dict[str, Tensor],
    a: Tensor,
    r: Tensor,
    s2: dict[str, Tensor],
    done: Tensor,
    gamma: float,
    m: int,
    stops: Tensor | None = None,
    q_all: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """HSPNav eq. 1 (Double DQN): Huber(Q(s, a), r + γ (1 − done) Q_target(s', a')); and y.

    a' = argmax_a' Q(s', a') over the moves (the centre pixel excluded), except where ``stops`` is true: there
    the stop check fires in s', so the policy's next action is the stop (the centre pixel), and the target
    values that one. Its own transition is stored as terminal with eq. 2's success reward, so the +10 of a
    successful stop reaches the moves that led to it. ``q_all`` is ``online(**s)`` where the caller has it.
    """
    q = (online(**s) if q_all is None else q_all).gather(1, a[:, None])[:, 0]
    with torch.no_grad():
        best = masked_q(online(**s2), m).argmax(1, keepdim=True)
        if stops is not None:
            best = torch.where(stops[:, None], torch.full_like(best, centre_pixel(m)), best)
        y = r + gamma * (1.0 - done) * target(**s2).gather(1, best)[:, 0]
    return F.smooth_l1_loss(q, y), y


def dihedral(
    local: NDArray[np.uint8],
    values: NDArray[np.float32],
    k: int,
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Symmetry ``k`` of an ``(M, M)`` local map and its teacher's values ``(M · M,)`` about the robot.

    ``k`` in 0-7: a quarter turn k mod 4 times, mirrored first for k ≥ 4. The robot stands at the corner the
    four central pixels share (:func:`~kgnav.graph.semantic_map.pixel_offset`: pixel centres lie half a
    cell from it), so the square's own symmetries turn the egocentric map about it: a quarter turn is the
    same world seen with the heading turned by 90°, a mirror the mirrored world. A pixel's value — the
    move's eq. 2 reward plus the oracle's return from where the move ends — depends on the world point the
    pixel names, not on the heading, so the values turn exactly with the map; the map itself turns up to
    the global map's nearest-cell sampling. The centre pixel ("no move", whose value is
    not a move's) comes out as NaN wherever it lands, and the loss leaves it out.
    """
    m = local.shape[0]
    grid = values.reshape(m, m).copy()
    grid.flat[centre_pixel(m)] = np.nan
    if k >= 4:
        local, grid = local[:, ::-1], grid[:, ::-1]
    turned_l = np.ascontiguousarray(np.rot90(local, k % 4))
    turned_v = np.ascontiguousarray(np.rot90(grid, k % 4)).reshape(-1)
    return turned_l, turned_v


DISTILL_TAU, DISTILL_WEIGHT = 0.02, 0.2


def rank_loss(q: Tensor, values: Tensor, tau: float = DISTILL_TAU) -> Tensor:
    """KL(softmax(values / τ) ‖ softmax(q / τ)), averaged over the batch: the teacher's ranking of the pixels.

    Policy distillation's loss (Rusu et al., 2016, "Policy Distillation", eq. 3: the teacher's Q-values
    sharpened by a temperature), here with the same τ on both sides so that q keeps the values' units.
    It is blind to a shift of q, so it never fights a TD target over the level of a state's values, only
    over their order. τ = 0.02 (our choice): the teacher's best pixel beats the median one by 0.1-0.2.
    """
    teacher, student = F.log_softmax(values / tau, 1), F.log_softmax(q / tau, 1)
    return F.kl_div(student, teacher, log_target=True, reduction="batchmean")


def teacher_q_loss(online: nn.Module, s: dict[str, Tensor], values: Tensor, m: int, target: str = "values") -> Tensor:
    """The Q-map's regression on the teacher's values, over the movable pixels (the centre, stop, excluded).

    Pixels whose value is NaN (the centre a :func:`dihedral` turn moves) are left out.

    ``"values"``: Huber(Q(s, a), Q_oracle(s, a)) averaged over the pixels. ``"advantage"``: the same split
    into a state's mean and each pixel's offset from it (the dueling network's V + A), one Huber term each:

        Huber(Q̄(s), Q̄_oracle(s)) + mean_a Huber(Q(s, a) − Q̄(s), Q_oracle(s, a) − Q̄_oracle(s)).

    Why the split (our choice): the mean depends on how far the unseen goal is, which the local map cannot
    show, so its error stays above 1 — where a Huber term's gradient is its sign, the same for every pixel
    of the state, and the plain loss carries nothing about which pixel is better. The offsets, which decide
    the argmax, then get a gradient of their own.

    ``"distill"``: the plain Huber term plus 0.2 × :func:`rank_loss`. The offsets' Huber term above is in
    its quadratic range (offsets of 0.1-0.2), so its gradient is a hundredth of the mean's; measured on the
    can-learn probe's 1,200 teacher states (a network started at the values' level,
    :meth:`~kgnav.systems.hspnav.model.HSPNavNet.start_at`, 600 steps): ``"advantage"`` 29 % of greedy
    pixels within 45° of the teacher's best and 0.12 value regret, ``"distill"`` 75-80 % and 0.014.
    """
    keep = torch.ones(m * m, dtype=torch.bool, device=values.device)
    keep[centre_pixel(m)] = False
    keep &= ~torch.isnan(values).any(0)
    q, v = online(**s)[:, keep], values[:, keep]
    if target == "values":
        return F.smooth_l1_loss(q, v)
    if target == "distill":
        return F.smooth_l1_loss(q, v) + DISTILL_WEIGHT * rank_loss(q, v)
    if target != "advantage":
        raise ConfigError("teacher_target", target, fix="'values', 'advantage' or 'distill'")
    q_mean, v_mean = q.mean(1, keepdim=True), v.mean(1, keepdim=True)
    return F.smooth_l1_loss(q_mean, v_mean) + F.smooth_l1_loss(q - q_mean, v - v_mean)
