"""The low-level navigator: multi-layer cross-attention of nodes over instruction tokens (AZHP eq. 9)."""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ZoneNavigator(nn.Module):
    """a^L = argmax_{i ∈ G*} CrossAttention(h_i, I) (AZHP eq. 9).

    Each layer is self-attention over the nodes of G_t, cross-attention from nodes to the instruction
    tokens, and a feed-forward block (post-norm); a linear head scores every node, and a separate head
    scores "stop" from the current node. Scores outside ``allowed`` (nodes not in the selected zone,
    padding, the current node) are −inf, recomputed from the mask given at every call.

    Args:
        dim: D_h.
        layers: Number of layers.
        heads: Attention heads.

    Shapes:
        nodes: ``(B, N, D)``; node_mask: ``(B, N)``; tokens: ``(B, L, D)``; token_mask: ``(B, L)``;
        current: ``(B,)`` index of the current node; allowed: ``(B, N)``
        output: encoded nodes ``(B, N, D)`` and logits ``(B, N + 1)`` (last column: stop)

    Examples:
        >>> nav = ZoneNavigator(16, layers=1, heads=2)
        >>> h, logits = nav(torch.randn(2, 4, 16), torch.ones(2, 4).bool(), torch.randn(2, 3, 16),
        ...                 torch.ones(2, 3).bool(), torch.tensor([0, 1]), torch.ones(2, 4).bool())
        >>> logits.shape
        torch.Size([2, 5])
    """

    def __init__(self, dim: int, layers: int = 2, heads: int = 4) -> None:
        super().__init__()
        self.layers = nn.ModuleList(
            nn.TransformerDecoderLayer(dim, heads, dim_feedforward=2 * dim, dropout=0.0, batch_first=True)
            for _ in range(layers)
        )
        self.score = nn.Sequential(nn.Linear(dim, dim), nn.ReLU(), nn.Linear(dim, 1))
        self.stop = nn.Sequential(nn.Linear(2 * dim, dim), nn.ReLU(), nn.Linear(dim, 1))

    def encode(self, nodes: Tensor, node_mask: Tensor, tokens: Tensor, token_mask: Tensor) -> Tensor:
        """Nodes after the cross-attention layers (the features SZP, GZS and SSM read)."""
        h = nodes
        for layer in self.layers:
            h = layer(h, tokens, tgt_key_padding_mask=~node_mask, memory_key_padding_mask=~token_mask)
        return h

    def logits(self, h: Tensor, sentence: Tensor, current: Tensor, allowed: Tensor) -> Tensor:
        """Node scores (−inf where not allowed) and the stop score, ``(B, N + 1)``."""
        node = self.score(h).squeeze(-1).masked_fill(~allowed, float("-inf"))
        here = h[torch.arange(h.shape[0]), current]
        stop = self.stop(torch.cat([here, sentence], dim=-1))
        return torch.cat([node, stop], dim=1)

    def forward(self, nodes: Tensor, node_mask: Tensor, tokens: Tensor, token_mask: Tensor, current: Tensor,
                allowed: Tensor) -> tuple[Tensor, Tensor]:  # fmt: skip
        """Encoded nodes and eq. (9)'s scores."""
        h = self.encode(nodes, node_mask, tokens, token_mask)
        sentence = (tokens * token_mask[..., None]).sum(1) / token_mask.sum(1, keepdim=True).clamp(min=1)
        return h, self.logits(h, sentence, current, allowed & node_mask)
