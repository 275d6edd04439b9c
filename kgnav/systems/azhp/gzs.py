"""GZS: goal-oriented zone selection (AZHP Sec. 3.3, eq. 8)."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

AZHP_DW = 128
"""AZHP Sec. 4.2: D_w = 128."""


class GoalZoneSelection(nn.Module):
    """zone_score_i = σ(Î W_I) · σ(z_i W_Z)ᵀ / √D_w (AZHP eq. 8); σ = tanh.

    The 1/√D_w scaling is the authors' code's (``chengaopro/AZHP``, ``zonemodel.py``; the paper omits it):
    without it the scores of D_w = 128 saturated products range over ±128 and the softmax is one-hot.

    Returns raw scores; the softmax over zones is applied once, by the caller that needs it (the
    selection is the arg-max, the RL policy and L_zs take one softmax).

    Args:
        dim: D_h.
        width: D_w (128).

    Shapes:
        sentence: ``(B, D)``; zones: ``(B, K, D)`` centre zone features; valid: ``(B, K)``
        output: ``(B, K)`` (−inf at invalid zones)

    Examples:
        >>> gzs = GoalZoneSelection(16, 8)
        >>> gzs(torch.randn(2, 16), torch.randn(2, 3, 16), torch.tensor([[1, 1, 0], [1, 1, 1]]).bool()).shape
        torch.Size([2, 3])
    """

    def __init__(self, dim: int, width: int = AZHP_DW) -> None:
        super().__init__()
        self.w_i = nn.Linear(dim, width, bias=False)
        self.w_z = nn.Linear(dim, width, bias=False)

    def forward(self, sentence: Tensor, zones: Tensor, valid: Tensor) -> Tensor:
        """Eq. (8) for every zone."""
        q = torch.tanh(self.w_i(sentence))[:, None, :]
        k = torch.tanh(self.w_z(zones))
        return ((q * k).sum(-1) / math.sqrt(q.shape[-1])).masked_fill(~valid, float("-inf"))
