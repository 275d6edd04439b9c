"""SSM: the state switcher (AZHP Sec. 3.4, eq. 10)."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from kgnav.systems.azhp.gzs import AZHP_DW

AZHP_THR_S = 0.5
"""Switching threshold THR_S ∈ [0, 1]; the paper gives no value, 0.5 is the neutral choice."""


class StateSwitcher(nn.Module):
    """state_score = sigmoid(σ(Î W_I′) · σ(h_c W_S) / √D_w) (AZHP eq. 10); σ = tanh. Switch when ≥ THR_S.

    Args:
        dim: D_h.
        width: D_w.

    Shapes:
        sentence: ``(B, D)``; current: ``(B, D)`` feature of the current viewpoint
        output: ``(B,)`` probabilities

    Examples:
        >>> StateSwitcher(16, 8)(torch.randn(3, 16), torch.randn(3, 16)).shape
        torch.Size([3])
    """

    def __init__(self, dim: int, width: int = AZHP_DW) -> None:
        super().__init__()
        self.w_i = nn.Linear(dim, width, bias=False)
        self.w_s = nn.Linear(dim, width, bias=False)

    def logit(self, sentence: Tensor, current: Tensor) -> Tensor:
        """The pre-sigmoid score (for a numerically stable BCE)."""
        q, k = torch.tanh(self.w_i(sentence)), torch.tanh(self.w_s(current))
        return (q * k).sum(-1) / math.sqrt(q.shape[-1])  # 1/√D_w as the authors' code (see GoalZoneSelection)

    def forward(self, sentence: Tensor, current: Tensor) -> Tensor:
        """Eq. (10): the switch probability."""
        return torch.sigmoid(self.logit(sentence, current))
