"""SF-ODNav's successor features: the deep successor-feature network (DSFN) and its TD targets.

ψ^π(s, a) = E[Σ_t γ^t φ(s_t) | s_0 = s, a_0 = a] under the uniform random policy π̄ over valid actions
(SF-ODNav Sec. III-C, after Barreto et al.), learned from φ by a 3-layer MLP with the TD error of
eq. (6), or its multi-step form eq. (7), against a target network. The goal-conditioned Q-function is
Q(s, a) = ψ(s, a)ᵀ ψ(g, stay) (eq. 10).

Our readings: ψ̂^π(φ(s'), π(s')) in eqs. (6)-(7) is taken as the expectation over π̄'s valid actions
(:func:`policy_average`), the lower-variance estimator of the same quantity; actions that are invalid at
a state are never trained (the trajectories redraw them).

Examples:
    >>> import torch
    >>> net = SuccessorFeatures(dim=8, hidden=16)
    >>> psi = net(torch.randn(3, 8))
    >>> psi.shape, sf_q(psi, psi[:, 2]).shape
    (torch.Size([3, 4, 8]), torch.Size([3, 4]))
"""

from __future__ import annotations

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from kgnav.errors import ConfigError

__all__ = ["SF_DIM", "SuccessorFeatures", "closed_form", "policy_average", "sf_q", "sf_targets"]

SF_DIM = 512
"""SF-ODNav Sec. III-B/C: 512-d state embeddings φ and successor features ψ."""


class SuccessorFeatures(nn.Module):
    """DSFN: ψ(φ(s), a) for every action from φ(s), a 3-layer fully connected network (SF-ODNav Sec. III-C).

    Args:
        dim: Size of φ and of ψ (512 in the paper).
        actions: Number of actions (4: forward, left, stay, right).
        hidden: Width of the hidden layers.
        layers: Fully connected layers (3 in the paper).

    Shapes:
        phi: ``(B, dim)``; output: ``(B, actions, dim)``
    """

    def __init__(self, dim: int = SF_DIM, actions: int = 4, hidden: int = SF_DIM, layers: int = 3) -> None:
        super().__init__()
        if layers < 1:
            raise ConfigError("layers", layers, fix="at least one layer")
        self.dim, self.actions = dim, actions
        widths = [dim] + [hidden] * (layers - 1) + [actions * dim]
        blocks: list[nn.Module] = []
        for k, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
            blocks.append(nn.Linear(a, b))
            if k < layers - 1:
                blocks.append(nn.ReLU())
        self.net = nn.Sequential(*blocks)

    def forward(self, phi: Tensor) -> Tensor:
        """ψ(φ(s), ·) for each action."""
        out: Tensor = self.net(phi).view(phi.shape[0], self.actions, self.dim)
        return out


def policy_average(psi: Tensor, valid: Tensor) -> Tensor:
    """E_{a ~ π̄}[ψ(s, a)]: the mean of ψ over each state's valid actions.

    Shapes:
        psi: ``(B, A, D)``; valid: ``(B, A)`` bool; output: ``(B, D)``
    """
    w = valid.to(psi.dtype)
    return (psi * w[..., None]).sum(1) / w.sum(1, keepdim=True).clamp(min=1)


def sf_targets(phis: Tensor, psi_next: Tensor, gamma: float) -> Tensor:
    """The n-step TD target of eq. (7): Σ_{k<n} γ^k φ(s_k) + γ^n ψ̂(s_n, π̄(s_n)); n = 1 is eq. (6).

    Args:
        phis: ``(B, n, D)`` φ of s_0 .. s_{n-1} along the trajectory.
        psi_next: ``(B, D)`` the target network's ψ̂ at s_n under π̄ (zeros where the trajectory ended).
        gamma: Discount in (0, 1).

    Examples:
        >>> phis = torch.tensor([[[1.0], [1.0], [1.0]]])
        >>> sf_targets(phis, torch.tensor([[10.0]]), 0.5)  # 1 + 0.5 + 0.25 + 0.125 * 10
        tensor([[3.]])
    """
    if not 0.0 < gamma < 1.0:
        raise ConfigError("gamma", gamma, fix="a discount in (0, 1)")
    n = phis.shape[1]
    if n < 1:
        raise ConfigError("n", n, fix="n-step targets need at least one step")
    powers = gamma ** torch.arange(n, dtype=phis.dtype, device=phis.device)
    return (phis * powers[None, :, None]).sum(1) + gamma**n * psi_next


def sf_q(psi: Tensor, psi_goal_stay: Tensor) -> Tensor:
    """Q(s, a) = ψ(s, a)ᵀ ψ(g, stay) (SF-ODNav eq. 10).

    Shapes:
        psi: ``(B, A, D)``; psi_goal_stay: ``(B, D)``; output: ``(B, A)``
    """
    return torch.einsum("bad,bd->ba", psi, psi_goal_stay)


def closed_form(transitions: NDArray[np.int64], phi: NDArray[np.float64], gamma: float) -> NDArray[np.float64]:
    """Exact ψ(s, a) under π̄ for a deterministic world: Ψ = (I − γ P_π̄)⁻¹ Φ, ψ(s, a) = φ(s) + γ Ψ(T(s, a)).

    Args:
        transitions: ``(S, A)`` next state of each action, ``-1`` where it is invalid.
        phi: ``(S, D)`` features.
        gamma: Discount in (0, 1).

    Returns:
        ``(S, A, D)``; ``nan`` for invalid actions.
    """
    if not 0.0 < gamma < 1.0:
        raise ConfigError("gamma", gamma, fix="a discount in (0, 1)")
    s, a = transitions.shape
    valid = transitions >= 0
    p = np.zeros((s, s))
    rows = np.repeat(np.arange(s), a)[valid.reshape(-1)]
    np.add.at(p, (rows, transitions[valid]), 1.0)
    p /= valid.sum(1, keepdims=True)
    state_sf = np.linalg.solve(np.eye(s) - gamma * p, phi)  # Ψ(s) = E_a ψ(s, a)
    out = np.full((s, a, phi.shape[1]), np.nan)
    out[valid] = phi[np.nonzero(valid)[0]] + gamma * state_sf[transitions[valid]]
    return out
