"""The low-level navigator: multi-layer cross-attention of nodes over instruction tokens (AZHP eq. 9)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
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

    def encode(
        self,
        nodes: Tensor,
        node_mask: Tensor,
        tokens: Tensor,
        token_mask: Tensor,
        memory: Sequence[tuple[Tensor, Tensor]] | None = None,
        project: nn.Module | None = None,
    ) -> Tensor:
        """Nodes after the cross-attention layers (the features SZP, GZS and SSM read).

        The layers' projections and feed-forward blocks run on the real nodes only (:func:`packed_layer`),
        and the attention on several graphs to a row (:func:`pack_rows`); padded positions come out as
        zeros. ``memory``: each layer's instruction keys and values (:meth:`memory`), where the caller keeps
        them per episode; computed from ``tokens`` otherwise.
        ``project``: a row-wise input map applied first, to the real nodes' rows of ``nodes`` alone (the
        node inputs, ``(B, N, F)``, to D).
        """
        index = node_mask.nonzero(as_tuple=True)
        flat = node_mask.reshape(-1).nonzero().squeeze(1)  # the same nodes as positions of the (B N) rows
        b, n = node_mask.shape
        h = nodes.reshape(b * n, nodes.shape[-1]).index_select(0, flat)
        if project is not None:
            h = project(h)
        rows = pack_rows(node_mask, token_mask, index) if b > 1 else None
        for j, layer in enumerate(self.layers):
            kv = None if memory is None else memory[j]
            h = packed_layer(layer, h, index, node_mask, tokens, token_mask, kv, flat, rows)  # type: ignore[arg-type]
        return h.new_zeros(b * n, h.shape[-1]).index_copy_(0, flat, h).view(b, n, -1)

    def memory(self, tokens: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Each layer's cross-attention keys and values of the instruction tokens ``(B, L, D)``."""
        return [memory_kv(layer, tokens) for layer in self.layers]  # type: ignore[arg-type]

    def head_scores(self, h: Tensor, node_mask: Tensor, sentence: Tensor, current: Tensor) -> tuple[Tensor, Tensor]:
        """The unmasked node scores ``(B, N)`` (0 at padding) and the stop score ``(B, 1)``.

        The node head runs on the real nodes alone; several masks of one decision (:meth:`logits`'
        ``scores``) share one evaluation.
        """
        flat = node_mask.reshape(-1).nonzero().squeeze(1)
        b, n, d = h.shape
        scores = self.score(h.reshape(b * n, d).index_select(0, flat)).squeeze(-1)
        node = scores.new_zeros(b * n).index_copy_(0, flat, scores).view(b, n)
        here = h[torch.arange(b), current]
        return node, self.stop(torch.cat([here, sentence], dim=-1))

    def logits(
        self, h: Tensor, sentence: Tensor, current: Tensor, allowed: Tensor, scores: tuple[Tensor, Tensor] | None = None
    ) -> Tensor:
        """Node scores (−inf where not allowed) and the stop score, ``(B, N + 1)``.

        ``scores``: :meth:`head_scores` of this ``h`` where already computed (``allowed`` must lie within its
        ``node_mask``); computed on the nodes ``allowed`` names otherwise.
        """
        node, stop = self.head_scores(h, allowed, sentence, current) if scores is None else scores
        return torch.cat([node.masked_fill(~allowed, float("-inf")), stop], dim=1)

    def forward(
        self, nodes: Tensor, node_mask: Tensor, tokens: Tensor, token_mask: Tensor, current: Tensor, allowed: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Encoded nodes and eq. (9)'s scores."""
        h = self.encode(nodes, node_mask, tokens, token_mask)
        sentence = (tokens * token_mask[..., None]).sum(1) / token_mask.sum(1, keepdim=True).clamp(min=1)
        return h, self.logits(h, sentence, current, allowed & node_mask)


def _heads(x: Tensor, heads: int) -> Tensor:
    """``(B, N, D)`` -> ``(B, H, N, D / H)``."""
    b, n, d = x.shape
    return x.view(b, n, heads, d // heads).transpose(1, 2)


def memory_kv(layer: nn.TransformerDecoderLayer, memory: Tensor) -> tuple[Tensor, Tensor]:
    """The layer's cross-attention keys and values of ``memory`` ``(B, L, D)`` (its in-projection's K, V rows)."""
    ca, d = layer.multihead_attn, memory.shape[-1]
    w, bias = ca.in_proj_weight, ca.in_proj_bias
    bk, bv = (None, None) if bias is None else (bias[d : 2 * d], bias[2 * d :])
    return F.linear(memory, w[d : 2 * d], bk), F.linear(memory, w[2 * d :], bv)


@dataclass(frozen=True)
class RowPacking:
    """A batch's graphs placed several to an attention row, each attending only to its own nodes and tokens.

    CPU attention costs about the same per (row, head) problem from a few to a few tens of positions, and a
    batch of small graphs padded to its largest is mostly padding: placing them together, with
    block-diagonal masks, runs the same attention in a third as many problems or fewer.

    Attributes:
        rows, width: The node layout, ``rows × width`` positions.
        at: ``(T,)`` each real node's position there (in ``node_mask.nonzero()``'s order).
        self_mask: ``(rows, 1, width, width)`` true where a node may attend to a node (its own graph's).
        key_width: Token positions per row.
        tokens: ``(K,)`` the real tokens as positions of the ``(B L)`` flattened tokens; ``keys_at`` ``(K,)``
            their positions in the ``rows × key_width`` layout.
        cross_mask: ``(rows, 1, width, key_width)`` true where a node may attend to a token (its episode's).

    Positions that hold no node attend to every real position of their row (their outputs are dropped): no
    row of a mask is empty.
    """

    rows: int
    width: int
    at: Tensor
    self_mask: Tensor
    key_width: int
    tokens: Tensor
    keys_at: Tensor
    cross_mask: Tensor


def pack_rows(
    node_mask: Tensor, token_mask: Tensor, index: tuple[Tensor, ...] | None = None, min_width: int = 32
) -> RowPacking:
    """Place the graphs of ``node_mask`` ``(B, N)`` into attention rows, first fit by decreasing size.

    A row holds graphs up to ``max(N, min_width)`` nodes (``min_width`` bounded by the batch's nodes);
    ``token_mask`` ``(B, L)``: each episode's instruction tokens, placed in the rows of its nodes.
    ``index``: ``node_mask.nonzero(as_tuple=True)`` where the caller has it.
    """
    dev = node_mask.device
    b, n = node_mask.shape
    sizes, lengths = node_mask.sum(1).tolist(), token_mask.sum(1).tolist()
    width = max(n, min(min_width, sum(sizes)))
    fill: list[int] = []
    keys: list[int] = []
    row_of, col_of, key_of = [0] * b, [0] * b, [0] * b
    for e in sorted(range(b), key=lambda e: -sizes[e]):
        if not sizes[e]:
            continue
        r = next((r for r, used in enumerate(fill) if used + sizes[e] <= width), len(fill))
        if r == len(fill):
            fill.append(0)
            keys.append(0)
        row_of[e], col_of[e], key_of[e] = r, fill[r], keys[r]
        fill[r] += sizes[e]
        keys[r] += lengths[e]
    rows, key_width = max(len(fill), 1), max(max(keys, default=0), 1)
    start = torch.tensor([row_of[e] * width + col_of[e] for e in range(b)], device=dev)
    key_start = torch.tensor([row_of[e] * key_width + key_of[e] for e in range(b)], device=dev)
    episode, _ = node_mask.nonzero(as_tuple=True) if index is None else index
    rank = (node_mask.cumsum(1) - 1)[node_mask]  # each real node's place among its graph's
    at = start[episode] + rank
    owner = torch.full((rows * width,), -1, dtype=torch.long, device=dev).index_copy_(0, at, episode).view(rows, -1)
    tok_episode, tok_pos = token_mask.nonzero(as_tuple=True)
    tok_rank = (token_mask.cumsum(1) - 1)[token_mask]
    placed = node_mask.any(1)[tok_episode]  # a graph without nodes has no row: its tokens are not placed
    tok_episode, tok_pos, tok_rank = tok_episode[placed], tok_pos[placed], tok_rank[placed]
    keys_at = key_start[tok_episode] + tok_rank
    key_owner = torch.full((rows * key_width,), -1, dtype=torch.long, device=dev)
    key_owner = key_owner.index_copy_(0, keys_at, tok_episode).view(rows, -1)
    empty = (owner < 0)[:, :, None]

    def mask(keys_owner: Tensor) -> Tensor:
        same = (owner[:, :, None] == keys_owner[:, None, :]) & (keys_owner >= 0)[:, None, :]
        return torch.where(empty, (keys_owner >= 0)[:, None, :], same)[:, None]

    return RowPacking(
        rows, width, at, mask(owner), key_width, tok_episode * token_mask.shape[1] + tok_pos, keys_at, mask(key_owner)
    )


def packed_layer(
    layer: nn.TransformerDecoderLayer,
    x: Tensor,
    index: tuple[Tensor, Tensor],
    mask: Tensor,
    memory: Tensor,
    memory_mask: Tensor,
    kv: tuple[Tensor, Tensor] | None = None,
    flat: Tensor | None = None,
    rows: RowPacking | None = None,
) -> Tensor:
    """One post-norm ``nn.TransformerDecoderLayer`` (ReLU, no dropout) on packed nodes, with its own weights.

    The same function as ``layer(x_padded, memory, tgt_key_padding_mask=~mask,
    memory_key_padding_mask=~memory_mask)`` at the real nodes (tested), but the linear maps — nearly all of
    the work — run on the ``T`` real nodes instead of ``B × N`` padded slots (a third of a batch's slots are
    padding on houses); only the attention itself is padded, one graph to a row, or several to a row with
    ``rows`` (:func:`pack_rows`).

    Shapes:
        x: ``(T, D)`` real nodes, ``index`` their (row, position) in the ``(B, N)`` ``mask``;
        memory: ``(B, L, D)``; memory_mask: ``(B, L)``; kv: its keys and values, ``(B, L, D)`` each, when
        already projected (:func:`memory_kv`); output: ``(T, D)``; flat: the real nodes' positions in the
        ``B × N`` rows (``index`` flattened), when the caller has them

    Moving rows between the packed and the padded layout is ``index_copy_`` / ``index_select`` over the
    flattened rows (their backward passes are one copy each, where advanced indexing's sorts and
    accumulates), and the in-projection's output is split by ``chunk`` (one backward, where three slices
    each fill a zero tensor of the whole): the same values and gradients.
    """
    sa, ca = layer.self_attn, layer.multihead_attn
    heads, (b, n), d = sa.num_heads, mask.shape, x.shape[-1]
    if flat is None:
        flat = index[0] * n + index[1]
    keys, values = memory_kv(layer, memory) if kv is None else kv
    if rows is None:
        at, r, w, self_mask = flat, b, n, mask[:, None, None, :]
        cross_mask = memory_mask[:, None, None, :]
    else:
        at, r, w, self_mask, cross_mask = rows.at, rows.rows, rows.width, rows.self_mask, rows.cross_mask
        length = keys.shape[1]

        def place(t: Tensor) -> Tensor:  # (B, L, D) keys or values to the rows' layout
            real = t.reshape(b * length, d).index_select(0, rows.tokens)
            return t.new_zeros(r * rows.key_width, d).index_copy_(0, rows.keys_at, real).view(r, rows.key_width, d)

        keys, values = place(keys), place(values)
    qkv = F.linear(x, sa.in_proj_weight, sa.in_proj_bias)
    padded = x.new_zeros(r * w, 3 * d).index_copy_(0, at, qkv).view(r, w, 3 * d)
    q, k, v = (_heads(part, heads) for part in padded.chunk(3, dim=-1))
    attn = F.scaled_dot_product_attention(q, k, v, attn_mask=self_mask)
    y = attn.transpose(1, 2).reshape(r * w, d).index_select(0, at)
    x = layer.norm1(x + sa.out_proj(y))
    bias = ca.in_proj_bias
    projected = F.linear(x, ca.in_proj_weight[:d], None if bias is None else bias[:d])
    queries = x.new_zeros(r * w, d).index_copy_(0, at, projected).view(r, w, d)
    attn = F.scaled_dot_product_attention(
        _heads(queries, heads), _heads(keys, heads), _heads(values, heads), attn_mask=cross_mask
    )
    x = layer.norm2(x + ca.out_proj(attn.transpose(1, 2).reshape(r * w, d).index_select(0, at)))
    return layer.norm3(x + layer.linear2(F.relu(layer.linear1(x))))  # type: ignore[no-any-return]
