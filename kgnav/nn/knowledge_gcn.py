"""AKCR-AH's internal–external parallel knowledge reasoning (AIEPKR, Sec. 3.2.3) as two graph operators.

- :class:`ExternalGCN`: H_E^(k) = δ(Â_E H_E^(k−1) W_E^(k)), H_E^(0) = H_E, K = 2 (Sec. 3.2.3 A). Â_E is a
  fixed, pre-normalised ``torch.sparse_csr`` matrix (:func:`kgnav.knowledge.detector_graphs.gcn_normalise`);
  H_E are fixed text features of the node names. It does not depend on the step: one forward per batch
  serves every step of a rollout.
- :class:`InternalKnowledge`: the learnable internal graph over the detector's classes, H_I (C × D_w) and
  A_I (C × C, initialised from ConceptNet's edges between classes). Per step and agent, the classes it
  sees (≤ 100) index sub-matrices H_v^I = H_I[X], A_v^I = A_I[X, X]: gradients reach only the sampled
  rows and columns. Each layer fuses the internal and external features of a node, then propagates
  (Sec. 3.2.3 B).

The printed fusion formulas are garbled (their indices mix k and k−1); our reading, per node i and layer
k = 1..K, with h = h_{t−1} the policy's previous hidden state:

    e_X = H_v^X(k−1)[i] · W_h h / √D_w                       for X ∈ {I, E}
    (α_I, α_E) = softmax(e_I, e_E)                            (so α_I + α_E = 1)
    H̄(k−1)[i] = α_I H_v^I(k−1)[i] + α_E H_v^E(k−1)[i]
    H_v^I(k) = δ(Ã_v H̄(k−1) W_I^(k))

where H_v^E(k−1) are the sampled rows of the external GCN's layer k−1 and Ã_v is A_v^I made a valid
propagation matrix: ReLU (a learned weight stays non-negative), padding masked out, rows normalised to
sum 1 (our reconstruction; the paper leaves A_v^I's normalisation open). The 1/√D_w scaling is ours too
(unscaled 300-d dot products saturate the softmax at initialisation).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

__all__ = ["AKCR_DW", "AKCR_GCN_LAYERS", "ExternalGCN", "InternalKnowledge", "cosine_scores", "csr_tensor", "unit"]

AKCR_DW = 300
"""AKCR-AH Sec. 6.1.2: D_w = 300 (node feature width)."""
AKCR_GCN_LAYERS = 2
"""K = 2 reasoning steps (graph convolutions) on each graph (our choice; the paper says "multi-step")."""


def unit(x: Tensor, floor: float = 0.1) -> Tensor:
    """``x / max(‖x‖, floor)`` along the last axis: a cosine's normalisation whose gradient stays bounded.

    ``F.normalize``'s gradient at a zero vector is 1/eps (1e12): a zero start state h₀ makes its query zero at
    every episode's first step, and the gradient it then sends back is ~1e8. Below ``floor`` the vector is
    only scaled (by 1 / ``floor``).
    """
    out: Tensor = x / x.norm(dim=-1, keepdim=True).clamp(min=floor)
    return out


def cosine_scores(keys: Tensor, query: Tensor, tau: float) -> Tensor:
    """cos(k_i, q) / ``tau``: ``keys (B, N, D)``, ``query (B, D)`` -> ``(B, N)``, gradients bounded by :func:`unit`."""
    out: Tensor = torch.matmul(unit(keys), unit(query)[..., None])[..., 0] / tau
    return out


def csr_tensor(matrix: sp.spmatrix, dtype: torch.dtype = torch.float32) -> Tensor:
    """A scipy sparse matrix as a ``torch.sparse_csr`` tensor (int64 indices)."""
    m = sp.csr_matrix(matrix)
    with warnings.catch_warnings():  # torch flags sparse CSR as beta on every construction
        warnings.simplefilter("ignore", UserWarning)
        return torch.sparse_csr_tensor(
            torch.from_numpy(m.indptr.astype(np.int64)),
            torch.from_numpy(m.indices.astype(np.int64)),
            torch.from_numpy(m.data.astype(np.float32)).to(dtype),
            size=m.shape,
            check_invariants=False,
        )


class ExternalGCN(nn.Module):
    """H_E^(k) = δ(Â_E H_E^(k−1) W_E^(k)) over the whole external graph (AKCR-AH Sec. 3.2.3 A).

    Args:
        adjacency: ``(N_E, N_E)`` pre-normalised Â_E.
        features: ``(N_E, F)`` fixed node features (text embeddings of the node names).
        dim: D_w.
        layers: K.

    Shapes:
        output: ``K + 1`` tensors ``(N_E, D_w)``: H_E^(0) (the projected features), ..., H_E^(K).
    """

    def __init__(
        self,
        adjacency: sp.spmatrix,
        features: NDArray[np.floating] | Tensor,
        dim: int = AKCR_DW,
        layers: int = AKCR_GCN_LAYERS,
    ) -> None:
        super().__init__()
        x = torch.as_tensor(np.asarray(features, dtype=np.float32))
        self.register_buffer("features", x, persistent=False)
        self.adjacency = csr_tensor(adjacency)  # not a buffer: rebuilt from the graph files, moved by .to()
        self.project = nn.Linear(x.shape[1], dim) if x.shape[1] != dim else nn.Identity()
        self.layers = nn.ModuleList(nn.Linear(dim, dim, bias=False) for _ in range(layers))

    def _apply(self, fn: Any, recurse: bool = True) -> ExternalGCN:
        self.adjacency = fn(self.adjacency)
        super()._apply(fn, recurse)  # type: ignore[no-untyped-call]
        return self

    def forward(self) -> list[Tensor]:
        """Every layer's node features."""
        return self.propagate(self.project(self.features))

    def propagate(self, h: Tensor) -> list[Tensor]:
        """The K graph convolutions from H_E^(0) = ``h``: ``[h, H_E^(1), ..., H_E^(K)]``."""
        out = [h]
        for layer in self.layers:
            h = torch.relu(self.adjacency @ layer(h))  # Â (H W): the dense product first, N_E × D_w
            out.append(h)
        return out


class InternalKnowledge(nn.Module):
    """The learnable internal graph, sampled per step and fused with the external graph's features.

    Args:
        adjacency: ``(C, C)`` initial A_I (normalised ConceptNet edges between the classes).
        features: ``(C, D_w)`` initial H_I (the classes' rows of H_E^(0) is a good start).
        hidden: Size of the policy's hidden state h_{t−1}.
        dim: D_w.
        layers: K.
        fuse: Fuse each layer with the external graph's features (``False``: the internal graph alone, no
            W_h; AKCR-AH's NK ablation).
        tau: Score the fusion by cosine / ``tau`` instead of the dot product / √D_w (ours: the dot products
            are ~1e-3 at the start, so α stays at ½ and W_h gets ~1e-6 of the gradient).

    Shapes:
        classes: ``(B, M)`` class indices seen by each agent, ``-1`` padding (M ≤ 100).
        h: ``(B, hidden)``.
        external: ``K + 1`` tensors ``(N_E, D_w)`` from :class:`ExternalGCN` (rows 0..C−1 are the classes).
        output: ``(B, M, D_w)`` H_v^I(K) (zero at padding) and ``(B, M, K, 2)`` the (α_I, α_E) of each layer.
    """

    def __init__(
        self,
        adjacency: NDArray[np.floating] | Tensor,
        features: NDArray[np.floating] | Tensor,
        hidden: int,
        dim: int = AKCR_DW,
        layers: int = AKCR_GCN_LAYERS,
        fuse: bool = True,
        tau: float | None = None,
    ) -> None:
        super().__init__()
        self.a = nn.Parameter(torch.as_tensor(np.asarray(adjacency, dtype=np.float32)).clone())
        self.h = nn.Parameter(torch.as_tensor(np.asarray(features, dtype=np.float32)).clone())
        self.query = nn.Linear(hidden, dim, bias=False) if fuse else None  # W_h
        self.layers = nn.ModuleList(nn.Linear(dim, dim, bias=False) for _ in range(layers))  # W_I^(k)
        self.scale = 1.0 / math.sqrt(dim)
        self.tau = tau

    def forward(self, classes: Tensor, h: Tensor, external: list[Tensor] | None) -> tuple[Tensor, Tensor]:
        """H_v^I(K) of the sampled sub-graphs and the fusion weights (``external=None``: no fusion, α_I = 1)."""
        valid = classes >= 0
        idx = classes.clamp(min=0)
        sub = self.a[idx[:, :, None], idx[:, None, :]]  # (B, M, M): A_I[X, X], gradient to those cells only
        pair = valid[:, :, None] & valid[:, None, :]
        sub = torch.relu(sub) * pair
        adjacency = sub / sub.sum(-1, keepdim=True).clamp(min=1e-6)
        if (external is None) != (self.query is None):
            raise ValueError("external features are given exactly when the internal graph fuses them")
        q = None if self.query is None else self.query(h)[:, None, :]  # (B, 1, D)
        if q is not None:
            q = q * self.scale if self.tau is None else unit(q) / self.tau
        x = self.h[idx]  # (B, M, D): H_I[X]
        alphas = []
        flat = valid.flatten()
        for k, layer in enumerate(self.layers):
            if external is None:  # the internal graph alone (AKCR-AH's NK ablation)
                alpha = torch.cat([torch.ones_like(x[..., :1]), torch.zeros_like(x[..., :1])], dim=-1)
                fused = x
            else:
                assert q is not None
                e_feat = external[k][idx]  # H_v^E(k−1)
                keys = (x, e_feat) if self.tau is None else (unit(x), unit(e_feat))
                scores = torch.stack([(keys[0] * q).sum(-1), (keys[1] * q).sum(-1)], dim=-1)
                alpha = torch.softmax(scores, dim=-1)  # (B, M, 2)
                fused = alpha[..., :1] * x + alpha[..., 1:] * e_feat  # H̄(k−1)
            # W_I^(k) on the sampled nodes only (padding is most of a batch's (B, M) rows)
            projected = fused.new_zeros(fused.shape).flatten(0, 1).index_put((flat,), layer(fused.flatten(0, 1)[flat]))
            x = torch.relu(adjacency @ projected.view_as(fused))
            alphas.append(alpha)
        return x * valid[..., None], torch.stack(alphas, dim=2)
