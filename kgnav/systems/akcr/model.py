"""AKCR-AH's network (Appl. Sci. 2022, 12, 7053): knowledge-enabled cross-modal and room reasoning, memory transformer.

One step for a batch of agents in ASKNAV's local action layout (a neighbour slot, stay, stop); D directions
are the neighbours plus "here" (what stay and stop look at):

1. Language (Sec. 3.2.1): a Transformer encoder with position embeddings over the instruction's token
   embeddings gives Ê; Î^R_t and Î^o_t attend over it with W_R h_{t−1} and W_O h_{t−1} (eqs. 1-2).
2. Vision (Sec. 3.2.2): a direction's feature v̂_j is its embedded object labels (mean) plus its geometry
   (relative heading as sin / cos, elevation, distance, label count; the memory policy on the routed path
   also whether the agent has been there) — no images here; F^v_t attends over the directions with W_v h_{t−1} (eq. 3).
3. Knowledge (Sec. 3.2.3, :mod:`kgnav.nn.knowledge_gcn`): the classes seen from here and from the
   neighbours (≤ 100) index the internal graph, fused with the external GCN; Î^o_t is enriched by attention
   over the class nodes of H_E^(K) (W_f), then F^o_t attends over the sampled nodes' H_v^I(K) (W_o). We
   also pool F^o per direction (the same attention, restricted to that direction's classes) so that each
   action sees its own object evidence — the paper scores actions on [v_t, c_t] only and leaves how v_t
   carries objects open.
4. Rooms (Sec. 3.2.4): P^R_I = softmax(FC(Î^R_t)), P^R_j = softmax(FC(X_j)) from a direction's bag of
   labels, s_j = P^R_I A_R P^R_j with a learnable A_R initialised from the training houses' room
   transitions, repeated into c_j ∈ R^128.
5. Memory (Sec. 3.3): m_t = [F^v_t, F^o_t, Î^R_t, Î^o_t] (projected to D_h); h_t = f(m_0..m_t), a causal
   Transformer decoder with a step embedding (only the new token is computed each step: earlier tokens'
   keys and values are cached, which is exact for a causal stack); p_t = softmax([v_j, F^o_j, c_j] W_a h_t)
   over the valid actions (eq. 8); the memory policy on the routed path appends e_j, the target evidence
   (:meth:`AKCRModel.target_evidence`). VNLA-Direct keeps its inputs.

Steps 3 and 4 follow one of two knowledge paths (``AKCRConfig.knowledge_path``): ``routed`` (the default)
keeps the equations' parts and makes each carry signal to the action (a residual enrichment over the
sub-graph around what is seen, cosine attentions with a temperature, a centred log room confidence, A_R
with a self-transition); ``paper`` is the printed form as first read, kept for the runs trained on it.
:meth:`AKCRModel.knowledge` gives both, and what was measured on the paper's.

Variants (Sec. 6.1, :data:`AKCR_VARIANTS`): NK is AK without the external graph (routed: the same
internal-graph label path and room reasoning; paper: object features from label embeddings only, no room
reasoning); the ask switch (NQ) lives in the environment wrapper; ``policy="lstm"`` is VNLA-Direct's
encoder-decoder (an LSTM over the instruction, an LSTM cell with attention over it, on label embeddings).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from kgnav.errors import ConfigError
from kgnav.nn.knowledge_gcn import AKCR_DW, AKCR_GCN_LAYERS, ExternalGCN, InternalKnowledge
from kgnav.systems.akcr.inputs import KnowledgeInputs, Memory, StepInputs, _union
from kgnav.systems.akcr.knowledge import KnowledgeStep, attend, dot_scores, neighbour_table, pool

__all__ = ["AKCR_DH", "AKCR_VARIANTS", "AKCRConfig", "AKCRModel", "KnowledgeInputs", "Memory", "StepInputs"]

AKCR_DH = 512
"""AKCR-AH Sec. 6.1.2: D_h = 512 (the policy's hidden size)."""
AKCR_CONFIDENCE = 128
"""AKCR-AH Sec. 3.2.4: the confidence feature c_{t,i} ∈ R^{1×128}."""
AKCR_MAX_OBJECTS = 100
"""AKCR-AH Sec. 3.2.2: the detector keeps the N ≤ 100 most salient objects."""
AKCR_VARIANTS: dict[str, dict[str, Any]] = {
    "AK": {"external": True, "ask": True, "policy": "memory"},
    "NQ": {"external": True, "ask": False, "policy": "memory"},
    "NK": {"external": False, "ask": True, "policy": "memory"},
    "NQK": {"external": False, "ask": False, "policy": "memory"},
    "vnla-direct": {"external": False, "ask": True, "policy": "lstm"},
}
"""AKCR-AH Sec. 6.1 / Fig. 5: the full model, No Query, No Knowledge, neither, and VNLA-Direct.

Each row removes one thing: NQ never asks; NK is AK without the external (ConceptNet) graph, keeping the
label path through the internal graph and the room reasoning (in the ``routed`` knowledge path; in the
``paper`` one NK also loses those); NQK both; VNLA-Direct is the LSTM encoder-decoder on label embeddings.
"""
KnowledgePath = Literal["routed", "paper"]
"""How the knowledge reaches the action (:class:`AKCRConfig`'s ``knowledge_path``)."""
AKCRVariant = Literal["AK", "NQ", "NK", "NQK", "vnla-direct"]
"""An :data:`AKCR_VARIANTS` name (a checked choice on the command line)."""
GEOMETRY = 5
"""sin / cos of the relative heading, elevation, distance (m), label count (/ 10); the memory policy on the routed
path adds a sixth, whether the agent has been at the node (the env's explored map: ``observation["visited"]``),
and with ``AKCRConfig.revisits`` a seventh and eighth, its arrivals there and whether the last move came from it."""


@dataclass(frozen=True)
class AKCRConfig:
    """AKCR-AH's numbers; paper-fixed values cite the paper, the rest are ours (reported).

    Attributes:
        variant: One of :data:`AKCR_VARIANTS`.
        width: D_w = 300 (Sec. 6.1.2).
        hidden: D_h = 512 (Sec. 6.1.2).
        confidence: Size of c_t (128, Sec. 3.2.4).
        gcn_layers: K graph convolutions on each graph (2).
        memory_layers: Layers of the memory transformer (2; the paper does not say).
        heads: Attention heads of the language encoder and the memory transformer (4).
        max_objects: Classes sampled per step (≤ 100, Sec. 3.2.2).
        top_k: ConceptNet facts per class in the external graph (5, Sec. 6.1.2).
        lambda_il: λ1 = 1 (Sec. 6.1.2).
        lambda_room: λ2 = 0.8 (Sec. 6.1.2).
        lr: Adam 1e-4 (Sec. 6.1.2).
        batch: Episodes per update (100, Sec. 6.1.2).
        max_tokens: Instruction tokens kept.
        knowledge_path: ``"routed"`` (ours, the default) or ``"paper"`` (the printed equations as we first read
            them; runs saved before the routed path load as ``"paper"``). See :meth:`AKCRModel.knowledge`.
        neighbours: Routed path: external-graph neighbours of each class seen that join the sub-graph the
            object query attends over (ours).
        room_self: Routed path: the weight of "stay in the room" in A_R's initial value,
            (1 − β) T + β I with T the houses' door transitions (ours).
        enrich_tau: Routed path: the temperature of the enrichment's cosine attention (ours).
        revisits: Memory policy on the routed path: each direction also says how often the agent arrived
            there (for "here": before now) and whether it is where the last move came from (ours; runs
            saved before it load without). Without them a policy that imitates the shortest-path teacher
            learns that a visited neighbour is often the teacher's move (the way back after a wrong one)
            and walks back and forth: see :class:`~kgnav.systems.akcr.inputs.Visits`.
    """

    variant: AKCRVariant = "AK"
    width: int = AKCR_DW
    hidden: int = AKCR_DH
    confidence: int = AKCR_CONFIDENCE
    gcn_layers: int = AKCR_GCN_LAYERS
    memory_layers: int = 2
    heads: int = 4
    max_objects: int = AKCR_MAX_OBJECTS
    top_k: int = 5
    lambda_il: float = 1.0
    lambda_room: float = 0.8
    lr: float = 1e-4
    batch: int = 100
    max_tokens: int = 24
    knowledge_path: KnowledgePath = "routed"
    neighbours: int = 4
    room_self: float = 0.5
    enrich_tau: float = 0.1
    revisits: bool = True

    def __post_init__(self) -> None:
        if self.variant not in AKCR_VARIANTS:
            raise ConfigError("variant", self.variant, fix=f"one of {', '.join(AKCR_VARIANTS)}")
        for name in ("width", "hidden", "confidence", "gcn_layers", "memory_layers", "heads", "max_objects", "batch"):
            if getattr(self, name) < 1:
                raise ConfigError(name, getattr(self, name), fix="a positive size")
        if self.hidden % self.heads or self.width % self.heads:
            raise ConfigError("heads", self.heads, fix=f"divide hidden ({self.hidden}) and width ({self.width})")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError("lr", self.lr, fix="a positive, finite learning rate (the paper's 1e-4)")
        if self.knowledge_path not in ("routed", "paper"):
            raise ConfigError("knowledge_path", self.knowledge_path, fix="routed or paper")
        if self.neighbours < 0:
            raise ConfigError("neighbours", self.neighbours, fix="0 or more external neighbours per class")
        if not (math.isfinite(self.enrich_tau) and self.enrich_tau > 0):
            raise ConfigError("enrich_tau", self.enrich_tau, fix="a positive temperature (0.1)")
        if not 0.0 <= self.room_self <= 1.0:
            raise ConfigError("room_self", self.room_self, fix="a weight in [0, 1]")

    @property
    def external(self) -> bool:
        """Whether the external (ConceptNet) graph is on (AK, NQ)."""
        return bool(AKCR_VARIANTS[self.variant]["external"])

    @property
    def knowledge(self) -> bool:
        """Whether the internal graph and room reasoning are on: AK, NQ, NK, NQK routed; AK, NQ on the paper path."""
        if self.knowledge_path == "paper":
            return self.external
        return self.policy == "memory"

    @property
    def ask(self) -> bool:
        """Whether the agent may ask the assistant (AK, NK, VNLA-Direct)."""
        return bool(AKCR_VARIANTS[self.variant]["ask"])

    @property
    def policy(self) -> str:
        """``"memory"`` (the memory transformer) or ``"lstm"`` (VNLA-Direct)."""
        return str(AKCR_VARIANTS[self.variant]["policy"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return asdict(self)


class _DecoderLayer(nn.Module):
    """Pre-LN causal self-attention over the memory plus a feed-forward block, one new token at a time."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.ff = nn.Sequential(nn.Linear(dim, 2 * dim), nn.GELU(), nn.Linear(2 * dim, dim))

    def forward(self, x: Tensor, past: Tensor | None, valid: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """The new token's output and the layer's bank with it; ``valid (B, T)`` masks others' entries."""
        seq = x[:, None] if past is None else torch.cat([past, x[:, None]], dim=1)
        normed = self.norm1(seq)
        ignore = None
        if valid is not None:
            ignore = ~torch.cat([valid, valid.new_ones((valid.shape[0], 1))], dim=1)
        y = x + self.attn(normed[:, -1:], normed, normed, key_padding_mask=ignore, need_weights=False)[0][:, 0]
        return y + self.ff(self.norm2(y)), seq


class AKCRModel(KnowledgeStep, nn.Module):
    """AKCR-AH (or an ablation, or VNLA-Direct); see the module docstring.

    Args:
        config: Sizes and the variant.
        inputs: Vocabularies, graphs and fixed features.
    """

    def __init__(self, config: AKCRConfig, inputs: KnowledgeInputs) -> None:
        super().__init__()
        self.config, self.inputs = config, inputs
        w, h, c = config.width, config.hidden, config.confidence
        v = len(inputs.labels)
        self.num_rooms = max(1, len(inputs.rooms))
        self.register_buffer("label_features", torch.as_tensor(inputs.label_features), persistent=False)
        self.register_buffer("label_classes", torch.as_tensor(inputs.label_classes), persistent=False)
        routed = config.knowledge_path == "routed"
        reads = routed and config.policy == "memory"  # VNLA-Direct keeps its inputs
        self.revisits = reads and config.revisits
        self.geometry = GEOMETRY + int(reads) + 2 * int(self.revisits)
        self.label_proj = nn.Linear(inputs.label_features.shape[1], w)
        self.direction = nn.Linear(w + self.geometry, w)
        features = np.asarray(inputs.label_features, np.float32)
        unit_labels = features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-8)
        self.register_buffer("unit_labels", torch.as_tensor(unit_labels), persistent=False)
        self.token_proj = nn.Linear(inputs.token_dim, w)
        unused = config.knowledge_path == "paper"  # runs saved before hold VNLA-Direct's unused modules too
        if config.policy == "memory" or unused:
            self.position = nn.Embedding(config.max_tokens, w)
        if config.policy == "memory":
            layer = nn.TransformerEncoderLayer(w, config.heads, 2 * w, dropout=0.0, batch_first=True, norm_first=True)
            self.language = nn.TransformerEncoder(layer, 1, enable_nested_tensor=False)
        else:
            self.encoder_lstm = nn.LSTM(w, w, batch_first=True)
        self.w_r, self.w_o, self.w_v = (
            nn.Linear(h, w, bias=False),
            nn.Linear(h, w, bias=False),
            nn.Linear(h, w, bias=False),
        )
        if config.knowledge:
            classes = inputs.internal.shape[0]
            with torch.no_grad():
                if config.external:
                    self.external = ExternalGCN(inputs.external, inputs.node_features, w, config.gcn_layers)
                    start = self.external()[0][:classes].detach().numpy()
                else:  # NK: the same start, the class names' text features through a (fixed) projection
                    names = torch.as_tensor(inputs.node_features[:classes])
                    start = nn.Linear(names.shape[1], w)(names).numpy() if names.shape[1] != w else names.numpy()
            tau = config.enrich_tau if routed else None
            self.internal = InternalKnowledge(
                inputs.internal, start, h, w, config.gcn_layers, fuse=config.external, tau=tau
            )
            if config.external:
                self.w_f = nn.Linear(w, w, bias=False)
                if routed:  # the object query starts by attending to the nodes that resemble it
                    nn.init.eye_(self.w_f.weight)
                    table = neighbour_table(inputs.external, classes, config.neighbours)
                    self.register_buffer("neighbours", torch.as_tensor(table), persistent=False)
            self.w_obj = nn.Linear(w, w, bias=False)
            self.room_lang = nn.Linear(w, self.num_rooms)
            self.room_vis = nn.Linear(v, self.num_rooms)
            prior = np.asarray(inputs.room_transitions, dtype=np.float64)
            if routed:
                prior = (1.0 - config.room_self) * prior + config.room_self * np.eye(len(prior))
            self.a_r = nn.Parameter(torch.as_tensor(prior, dtype=torch.float32).clone())
        self.evidence = 8 * max(1, c // 8) if reads else 0  # the target evidence block (routed path)
        self.actions = nn.Embedding(2, w + w + c)  # stay, stop markers added to "here"
        self.w_a = nn.Linear(w + w + c + self.evidence, h, bias=False)
        if config.policy == "memory" or unused:
            self.token = nn.Linear(4 * w, h)
        if config.policy == "memory":
            self.step_embedding = nn.Embedding(64, h)
            self.decoder = nn.ModuleList(_DecoderLayer(h, config.heads) for _ in range(config.memory_layers))
        else:
            self.cell = nn.LSTMCell(4 * w, h)
        self.h0 = nn.Parameter(torch.zeros(h))

    # ------------------------------------------------------------------ inputs
    @property
    def device(self) -> torch.device:
        """Where the parameters live."""
        return self.h0.device

    def featurise(self, observations: list[dict[str, Any]]) -> StepInputs:
        """Batched tensors of one step's observations (local layout)."""
        cfg, dev = self.config, self.device
        nbrs = np.stack([o["neighbours"] for o in observations])
        degree = max(1, int((nbrs >= 0).sum(axis=1).max()))
        here = np.stack([o["labels"] for o in observations])[:, None, :]
        seen = np.stack([o["neighbour_labels"] for o in observations])[:, :degree]
        labels = np.concatenate([seen, here], axis=1)  # (B, J, L)
        far = None
        if self.evidence:  # metres to each label's object: the target evidence's nearness
            far = np.concatenate(
                [
                    np.stack([o["neighbour_label_distances"] for o in observations])[:, :degree],
                    np.stack([o["label_distances"] for o in observations])[:, None, :],
                ],
                axis=1,
            )
        geo = np.zeros((len(observations), degree + 1, self.geometry), np.float32)
        g = np.stack([o["neighbour_geometry"] for o in observations])[:, :degree]
        geo[:, :degree, 0], geo[:, :degree, 1] = np.sin(g[..., 0]), np.cos(g[..., 0])
        geo[:, :degree, 2], geo[:, :degree, 3] = g[..., 1], g[..., 2]
        geo[..., 4] = (labels >= 0).sum(-1) / 10.0
        if self.geometry > GEOMETRY:  # been there: the neighbour, and "here" always
            visited = np.stack([o["visited"] for o in observations])
            geo[:, :degree, 5] = np.take_along_axis(visited, np.clip(nbrs[:, :degree], 0, None), 1) * (
                nbrs[:, :degree] >= 0
            )
            geo[:, degree, 5] = 1.0
        if self.revisits:  # arrivals (capped at 3) and the way back (Visits: the policy's own walk; none: zeros)
            none = np.zeros(nbrs.shape[1], np.float32)
            arrivals = np.stack([o.get("arrivals", none) for o in observations])[:, :degree]
            geo[:, :degree, 6] = np.minimum(arrivals, 3) / 3
            geo[:, degree, 6] = np.minimum([o.get("here_before", 0) for o in observations], 3) / 3
            came = np.array([o.get("came_from", -1) for o in observations])[:, None]
            geo[:, :degree, 7] = (nbrs[:, :degree] == came) & (came >= 0)
        valid = np.concatenate([nbrs[:, :degree] >= 0, np.ones((len(observations), 1), bool)], axis=1)
        lookup = self.inputs.label_classes
        cls = np.where(labels >= 0, lookup[np.clip(labels, 0, None)], -1)
        union, member = _union(cls, cfg.max_objects)
        seen, seen_member = _union(labels, cfg.max_objects)
        b, j = valid.shape
        bag = np.zeros((b, j, len(self.inputs.labels)), np.float32)
        bi, ji, li = np.nonzero(labels >= 0)
        np.add.at(bag, (bi, ji, labels[bi, ji, li]), 1.0)
        mask = np.stack([o["action_mask"] for o in observations]).astype(bool)

        def t(a: Any, dt: torch.dtype = torch.long) -> Tensor:
            return torch.as_tensor(a, dtype=dt, device=dev)

        return StepInputs(
            t(labels),
            t(geo, torch.float32),
            t(valid, torch.bool),
            t(union),
            t(member, torch.bool),
            t(seen),
            t(seen_member, torch.bool),
            t(bag, torch.float32),
            degree,
            t(mask, torch.bool),
            None if far is None else t(far, torch.float32),
        )

    def encode_instructions(self, tokens: list[NDArray[np.float32]]) -> tuple[Tensor, Tensor, Tensor]:
        """Ê ``(B, T, D_w)``, its padding mask ``(B, T)`` (True: a token) and the tokens' unit text features.

        The unit features ``(B, T, D_text)`` are the text encoder's token vectors scaled to norm 1 (zeros
        pad): the label names' features come from the same encoder, so the routed path's target evidence
        (:meth:`target_evidence`) compares the two without learning the comparison.
        """
        cfg = self.config
        n = max(1, min(cfg.max_tokens, max(len(x) for x in tokens)))
        x = np.zeros((len(tokens), n, tokens[0].shape[1] if tokens[0].size else self.inputs.token_dim), np.float32)
        mask = np.zeros((len(tokens), n), bool)
        for i, e in enumerate(tokens):
            k = min(n, len(e))
            x[i, :k], mask[i, :k] = e[:k], True
        mask[:, 0] = True  # an empty instruction still has one (zero) token
        raw = torch.as_tensor(x, device=self.device)
        xt = self.token_proj(raw)
        pad = torch.as_tensor(mask, device=self.device)
        unit = raw / raw.norm(dim=-1, keepdim=True).clamp(min=1e-8)
        if cfg.policy == "memory":
            xt = xt + self.position(torch.arange(n, device=self.device))[None]
            return self.language(xt, src_key_padding_mask=~pad), pad, unit
        out, _ = self.encoder_lstm(xt)
        return out, pad, unit

    def external_features(self) -> list[Tensor] | None:
        """The external GCN's layers (once per batch forward), or None without the external graph."""
        return self.external() if self.config.knowledge and self.config.external else None

    def initial_state(self, batch: int) -> Tensor:
        """h_{−1}: a learned start state."""
        return self.h0.expand(batch, -1)

    # ------------------------------------------------------------------ one step
    def step(
        self,
        x: StepInputs,
        words: tuple[Tensor, Tensor, Tensor],
        h: Tensor,
        memory: Memory,
        external: list[Tensor] | None,
    ) -> dict[str, Tensor]:
        """One decision: logits over the env's actions, the new hidden state, the room distributions.

        Returns a dict with ``logits (B, A)`` (−inf where invalid), ``h (B, D_h)``, and with knowledge
        ``room_instruction (B, R)``, ``room_directions (B, J, R)`` (log-probabilities) and ``alpha``.
        """
        cfg = self.config
        tokens, pad, unit = words
        lab = self.label_proj(self.label_features)  # (V, D_w)
        b, j = x.valid.shape
        mean = torch.matmul(x.bag, lab) / x.bag.sum(-1, keepdim=True).clamp(min=1)  # (B, J, D_w)
        v_hat = torch.tanh(self.direction(torch.cat([mean, x.geometry], dim=-1)))  # (B, J, D_w)
        i_room = attend(tokens, self.w_r(h), pad)  # eq. 1
        object_scores = dot_scores(tokens, self.w_o(h))
        i_obj = pool(tokens, object_scores, pad)  # eq. 2
        f_v = attend(v_hat, self.w_v(h), x.valid)  # eq. 3
        out: dict[str, Tensor] = {}
        if cfg.knowledge:
            assert external is not None or not cfg.external
            f_o, f_dir, conf, i_obj, extras = self.knowledge(x, h, i_obj, i_room, external)
            out |= extras
        else:  # NK / NQK / VNLA-Direct: object evidence from label embeddings only, no room reasoning
            keys = lab[x.seen.clamp(min=0)]  # (B, U, D_w)
            scores = dot_scores(keys, self.w_o(h))
            f_o = pool(keys, scores, x.seen >= 0)
            f_dir = pool(keys, scores[:, None].expand(-1, j, -1), x.seen_member)
            conf = torch.zeros(b, j, cfg.confidence, device=self.device)
        if cfg.policy == "memory":
            m_t = self.token(torch.cat([f_v, f_o, i_room, i_obj], dim=-1))  # the scene memory token
            last = self.step_embedding.num_embeddings - 1
            y = m_t + self.step_embedding.weight[memory.step_index(b, self.device).clamp(max=last)]
            while len(memory.layers) < len(self.decoder):
                memory.layers.append(None)
            for k, layer in enumerate(self.decoder):
                y, memory.layers[k] = layer(y, memory.layers[k], memory.valid)
            if memory.valid is not None:
                memory.valid = torch.cat([memory.valid, memory.valid.new_ones((b, 1))], dim=1)
            h_new = y
        else:
            state = memory.lstm or (h, torch.zeros_like(h))
            h_new, c_new = self.cell(torch.cat([f_v, f_o, i_room, i_obj], dim=-1), state)
            memory.lstm = (h_new, c_new)
        memory.steps += 1
        if memory.row_steps is not None:
            memory.row_steps = memory.row_steps + 1
        feats = torch.cat([v_hat, f_dir, conf], dim=-1)  # (B, J, ·): [v_j, F^o_j, c_j]
        here = feats[:, -1:]
        candidates = torch.cat(
            [feats[:, :-1], here + self.actions.weight[None, :1], here + self.actions.weight[None, 1:]], 1
        )
        if self.evidence:  # moves read their direction's evidence, stop reads here's, in separate blocks
            e = self.target_evidence(x, unit, object_scores.masked_fill(~pad, float("-inf")))  # (B, J, 4)
            out["target_evidence"] = e.detach()
            k = self.evidence // 8
            block = candidates.new_zeros((b, j + 1, 8, k))
            block[:, : j - 1, :4] = e[:, :-1, :, None]
            block[:, j, 4:] = e[:, -1, :, None]
            candidates = torch.cat([candidates, block.flatten(2)], dim=-1)
        scores = (self.w_a(candidates) * h_new[:, None]).sum(-1) / math.sqrt(cfg.hidden)  # eq. 8
        full = scores.new_full((b, x.mask.shape[1]), float("-inf"))
        d = x.degree
        valid = torch.cat([x.valid[:, :-1], torch.ones(b, 2, dtype=torch.bool, device=self.device)], dim=1)
        cols = torch.cat(
            [
                torch.arange(d, device=self.device),
                torch.tensor([x.mask.shape[1] - 2, x.mask.shape[1] - 1], device=self.device),
            ]
        )
        full[:, cols] = scores.masked_fill(~valid, float("-inf"))
        out["logits"] = full.masked_fill(~x.mask, float("-inf"))
        out["h"] = h_new
        return out
