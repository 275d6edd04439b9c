"""SZP: scene-aware adaptive zone partition (AZHP Sec. 3.3, eqs. 6-7)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from kgnav.graph.zones import AZHP_THR_D


@dataclass
class Partition:
    """The output of a zone partition over a padded batch of graphs.

    Attributes:
        scores: ``(B, N, N)`` relation scores s_ij before the row softmax (−inf beyond THR_d).
        zones: ``(B, N, D)`` zone features Z = softmax(S) H.
        phi: ``(B, N)`` representative scores φ (−inf at padding).
        centres: ``(B, K)`` indices of the zone centres (top-N_z by φ; −1 pads graphs with fewer zones).
        probs: ``(B, N, K)`` P: softmax of s over the centre columns.
        assign: ``(B, N)`` zone of each node (by P, and by distance where no centre lies within THR_d).
    """

    scores: Tensor
    zones: Tensor
    phi: Tensor
    centres: Tensor
    probs: Tensor
    assign: Tensor


def centre_probs(scores: Tensor, centres: Tensor, dist: Tensor) -> tuple[Tensor, Tensor]:
    """P = softmax over the centre columns of s (AZHP Sec. 3.3), and each node's zone.

    A node with no centre within THR_d (all its centre scores −inf) is assigned to the nearest centre
    by distance, and its P row puts all mass there; the softmax is applied once.

    Shapes:
        scores: ``(B, N, N)``; centres: ``(B, K)`` (−1 pads); dist: ``(B, N, N)``
        output: ``(B, N, K)``, ``(B, N)``
    """
    valid = centres >= 0
    idx = centres.clamp(min=0)
    cols = torch.gather(scores, 2, idx[:, None, :].expand(-1, scores.shape[1], -1))
    cols = cols.masked_fill(~valid[:, None, :], float("-inf"))
    near = torch.gather(dist, 2, idx[:, None, :].expand(-1, dist.shape[1], -1)).masked_fill(
        ~valid[:, None, :], float("inf")
    )
    nearest = near.argmin(dim=2)
    isolated = torch.isinf(cols).all(dim=2)
    fallback = torch.nn.functional.one_hot(nearest, cols.shape[2]).bool() & isolated[..., None]
    cols = torch.where(isolated[..., None], torch.where(fallback, 0.0, float("-inf")), cols)
    probs = torch.softmax(cols, dim=2)
    return probs, probs.argmax(dim=2)


class SceneZonePartition(nn.Module):
    """SZP (AZHP eqs. 6-7).

    s_ij = σ([h_i W_H, h_j] W_S) where e_ij < THR_d, −inf elsewhere (eq. 6; a node is always its own
    neighbour, so THR_d = 0 leaves each node alone rather than undefined); row softmax; Z = S H;
    φ_i = sigmoid(z_i W_1 + Σ_{j: e_ij < THR_d} (z_i W_2 − z_j W_3)) (eq. 7); the top-N_z nodes by φ
    are the zone centres; P = softmax of s over the centre columns; nodes join the centre of highest P
    (a centre its own).
    σ in eq. 6 is LeakyReLU (the paper names only "an activation").

    Args:
        dim: D_h.
        thr_d: THR_d in metres (6, AZHP Table 5b).

    Shapes:
        h: ``(B, N, D)``; dist: ``(B, N, N)``; mask: ``(B, N)`` true for real nodes;
        n_zones: ``(B,)`` zone counts.

    Examples:
        >>> szp = SceneZonePartition(8)
        >>> h, dist = torch.randn(2, 5, 8), torch.rand(2, 5, 5) * 10
        >>> out = szp(h, dist, torch.ones(2, 5, dtype=torch.bool), torch.tensor([2, 1]))
        >>> out.centres.shape, out.assign.shape
        (torch.Size([2, 2]), torch.Size([2, 5]))
    """

    def __init__(self, dim: int, thr_d: float = AZHP_THR_D) -> None:
        super().__init__()
        self.thr_d = thr_d
        self.w_h = nn.Linear(dim, dim, bias=False)
        self.w_s = nn.Linear(2 * dim, 1, bias=False)
        self.w_1 = nn.Linear(dim, 1, bias=False)
        self.w_2 = nn.Linear(dim, 1, bias=False)
        self.w_3 = nn.Linear(dim, 1, bias=False)
        self.act = nn.LeakyReLU(0.2)

    def neighbours(self, dist: Tensor, mask: Tensor) -> Tensor:
        """``(B, N, N)`` true where e_ij < THR_d between real nodes, and on the diagonal."""
        eye = torch.eye(dist.shape[1], dtype=torch.bool, device=dist.device)[None]
        return ((dist < self.thr_d) | eye) & mask[:, :, None] & mask[:, None, :]

    def relation_scores(self, h: Tensor, near: Tensor) -> Tensor:
        """Eq. (6): s_ij, −inf outside the neighbourhood.

        [h_i W_H, h_j] W_S splits into two projections, and W_H folds into the first half of W_S:
        h_i W_H · W_S[:D] = h_i · (W_H W_S[:D]), one vector for every node instead of a D × D map per node.
        """
        d = h.shape[-1]
        left = h @ (self.w_h.weight.t() @ self.w_s.weight[0, :d])  # (B, N): h_i W_H · W_S[:D]
        right = h @ self.w_s.weight[0, d:]  # (B, N): h_j · W_S[D:]
        s: Tensor = self.act(left[:, :, None] + right[:, None, :])
        return s.masked_fill(~near, float("-inf"))

    def forward(self, h: Tensor, dist: Tensor, mask: Tensor, n_zones: Tensor) -> Partition:
        """Eqs. (6)-(7), centres, P and the assignment."""
        near = self.neighbours(dist, mask)
        scores = self.relation_scores(h, near)
        attn = torch.softmax(scores, dim=2).masked_fill(~mask[:, :, None], 0.0)
        z = attn @ h
        a2, a3 = self.w_2(z).squeeze(-1), self.w_3(z).squeeze(-1)  # (B, N)
        nf = near.float()
        diff = a2 * nf.sum(2) - (nf @ a3[..., None]).squeeze(-1)  # Σ_j (z_i W2 − z_j W3) over neighbours j
        phi = torch.sigmoid(self.w_1(z).squeeze(-1) + diff).masked_fill(~mask, float("-inf"))
        k = int(n_zones.max())
        top = phi.topk(min(k, phi.shape[1]), dim=1).indices
        keep = torch.arange(top.shape[1], device=h.device)[None] < torch.minimum(n_zones, mask.sum(1))[:, None]
        centres = torch.where(keep, top, -1)
        probs, assign = centre_probs(scores, centres, dist)
        b, k_idx = torch.nonzero(centres >= 0, as_tuple=True)
        assign = assign.clone()
        assign[b, centres[b, k_idx]] = k_idx  # a centre always belongs to its own zone
        return Partition(scores, z, phi, centres, probs, assign)
