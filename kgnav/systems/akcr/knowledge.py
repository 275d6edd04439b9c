"""AKCR-AH's knowledge step (Sec. 3.2.3-3.2.4): the sub-graph seen, enrichment, internal GCN, rooms, evidence.

:class:`KnowledgeStep` is the knowledge part of :class:`~kgnav.systems.akcr.model.AKCRModel` (its modules are
built there); the attention helpers are the model's, shared by the language, vision and knowledge parts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from kgnav.envs.nav_env import ASKNAV_SUCCESS_RADIUS
from kgnav.nn.knowledge_gcn import ExternalGCN, InternalKnowledge, cosine_scores
from kgnav.systems.akcr.inputs import KnowledgeInputs, StepInputs

__all__ = ["KnowledgeStep", "attend", "dot_scores", "neighbour_table", "pool"]


def neighbour_table(adjacency: Any, classes: int, n: int) -> NDArray[np.int64]:
    """``(C, n)``: each class's ``n`` strongest neighbours in the external graph Â_E (``-1`` pads; self excluded)."""
    import scipy.sparse as sp

    a = sp.csr_matrix(adjacency)
    out = np.full((classes, n), -1, np.int64)
    for c in range(classes):
        row = a.getrow(c)
        keep = row.indices != c
        cols, weights = row.indices[keep], row.data[keep]
        best = cols[np.argsort(-weights, kind="stable")[:n]]
        out[c, : len(best)] = best
    return out


def dot_scores(keys: Tensor, query: Tensor) -> Tensor:
    """k_i · q / √D for ``keys (B, N, D)`` and ``query (B, D)``: ``(B, N)`` (a batched matrix product)."""
    return torch.matmul(keys, query[..., None])[..., 0] / math.sqrt(keys.shape[-1])


def pool(keys: Tensor, scores: Tensor, mask: Tensor | None = None) -> Tensor:
    """Σ_i softmax_i(scores) k_i over the ``mask``-ed keys; ``scores (B, N)`` or ``(B, J, N)`` (one pool per j).

    A row with nothing to attend to pools to zero.
    """
    if mask is not None:
        scores = scores.masked_fill(~mask, float("-inf"))
        scores = torch.where(mask.any(-1, keepdim=True), scores, torch.zeros_like(scores))
    weights = torch.softmax(scores, dim=-1)
    if mask is not None:
        weights = weights * mask
    if weights.dim() == keys.dim():  # (B, J, N) weights over (B, N, D) keys
        return torch.bmm(weights, keys)
    return torch.bmm(weights[:, None], keys)[:, 0]


def attend(keys: Tensor, query: Tensor, mask: Tensor | None = None) -> Tensor:
    """Σ_i softmax_i(k_i · q) k_i (the paper's attention pooling), ``keys (B, N, D)``, ``query (B, D)``."""
    return pool(keys, dot_scores(keys, query), mask)


class KnowledgeStep:
    """The knowledge part of :class:`~kgnav.systems.akcr.model.AKCRModel` (which builds these modules)."""

    config: Any
    inputs: KnowledgeInputs
    external: ExternalGCN
    internal: InternalKnowledge
    w_f: nn.Linear
    w_obj: nn.Linear
    room_lang: nn.Linear
    room_vis: nn.Linear
    a_r: nn.Parameter
    unit_labels: Tensor
    neighbours: Tensor

    def knowledge(
        self, x: StepInputs, h: Tensor, i_obj: Tensor, i_room: Tensor, external: list[Tensor] | None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Tensor]]:
        """The knowledge step (Sec. 3.2.3-3.2.4): sub-graph gather, fusion, internal GCN, attentions, rooms.

        Returns F^o ``(B, D_w)``, F^o per direction ``(B, J, D_w)``, c ``(B, J, 128)``, the enriched Î^o and
        the room log-distributions, fusion weights and two diagnostics (``enrichment_entropy``: the
        enrichment attention's entropy over ln of its node count, 1 = uniform; ``confidence_spread``: the
        largest minus the smallest c_j over a state's valid directions).

        The paper's path, as printed: Î^o ← Σ_i softmax_i(H^E_i W_f Î^o) H^E_i over all N_E nodes, then
        s_j = P^R_I A_R P^R_j repeated into c_j. Measured on it: the attention is uniform over the 1,600
        class nodes (entropy ln 1600 on every input), so Î^o becomes their mean and the target is erased
        from the query, and s_j varies by ~4e-4 across a state's directions. The routed path (ours) keeps
        the equations' parts and makes each carry signal:

        - Î^o ← Î^o + Σ_{i∈S_t} softmax_i(cos(H^E_i, W_f Î^o) / τ) H^E_i (a residual), over S_t = the classes
          seen and their ``neighbours`` strongest external-graph neighbours (not all N_E nodes), W_f = I at
          the start so the query first attends to the nodes that resemble it, and a cosine with temperature
          τ (``enrich_tau``) so that the scores do not vanish with the features' norms (the dot products
          of the paper's form are ~1e-3 at the start: uniform attention, gradients of ~1e-7);
        - F^o's attention over the internal graph's nodes (W_o) and the internal / external fusion weights
          (W_h) are cosines with the same temperature, for the same reason;
        - A_R starts as (1 − β) T + β I (``room_self``: staying in a room reaches it);
        - c_j = log s_j − mean_j' log s_j' over the valid directions: the action head reads which
          direction is likelier to lead to the goal room, on a scale of nats instead of 1e-4.
        """
        cfg = self.config
        j = x.valid.shape[1]
        nodes, alpha = self.internal(x.classes, h, external)  # (B, M, D_w)
        extras: dict[str, Tensor] = {"alpha": alpha}
        if external is not None:
            if cfg.knowledge_path == "routed":
                sub = self._subgraph(x.classes)  # (B, S) external node ids, -1 pads
                keys = external[-1][sub.clamp(min=0)]  # (B, S, D_w)
                mask = sub >= 0
                anything = mask.any(-1, keepdim=True)  # a state that sees nothing: no term (and no NaN)
                scores = torch.where(mask, cosine_scores(keys, self.w_f(i_obj), cfg.enrich_tau), float("-inf"))
                weights = torch.softmax(torch.where(anything, scores, torch.zeros_like(scores)), dim=-1) * anything
                i_obj = i_obj + torch.bmm(weights[:, None], keys)[:, 0]
                count = (sub >= 0).sum(-1)
            else:
                c_nodes = external[-1][: self.internal.a.shape[0]]  # (C, D_w)
                weights = torch.softmax(self.w_f(i_obj) @ c_nodes.T / math.sqrt(c_nodes.shape[1]), dim=-1)
                i_obj = weights @ c_nodes  # Î^o enriched by the external graph's class nodes
                count = torch.full((len(weights),), weights.shape[1], device=weights.device)
            entropy = -(weights * weights.clamp(min=1e-12).log()).sum(-1)
            extras["enrichment_entropy"] = (entropy / count.clamp(min=2).log()).detach()
        if cfg.knowledge_path == "routed":  # a cosine with temperature, as the enrichment's
            scores = cosine_scores(nodes, self.w_obj(i_obj), cfg.enrich_tau)
        else:
            scores = dot_scores(nodes, self.w_obj(i_obj))  # (B, M)
        f_o = pool(nodes, scores, x.classes >= 0)
        f_dir = pool(nodes, scores[:, None].expand(-1, j, -1), x.member)  # the same attention, per direction
        p_lang = torch.log_softmax(self.room_lang(i_room), dim=-1)  # P^R_I (Sec. 3.2.4)
        p_dir = torch.log_softmax(self.room_vis(x.bag), dim=-1)  # P^R_j
        s = torch.einsum("br,rq,bjq->bj", p_lang.exp(), self.a_r, p_dir.exp())  # s_t = P_I A_R P_j
        if cfg.knowledge_path == "routed":
            log_s = torch.log(s.clamp(min=1e-6))
            mean = (log_s * x.valid).sum(-1, keepdim=True) / x.valid.sum(-1, keepdim=True).clamp(min=1)
            s = (log_s - mean) * x.valid
        spread = torch.where(x.valid, s, float("-inf")).amax(-1) - torch.where(x.valid, s, float("inf")).amin(-1)
        extras["confidence_spread"] = spread.detach()
        conf = s[..., None].expand(-1, -1, cfg.confidence)
        return f_o, f_dir, conf, i_obj, {"room_instruction": p_lang, "room_directions": p_dir, **extras}

    def target_evidence(self, x: StepInputs, unit: Tensor, object_scores: Tensor) -> Tensor:
        """e_j ``(B, J, 4)``: how well, and how near, direction j sees the instruction's object (routed path).

        Two matches, each as it is and weighted by nearness (exp(−d / 2 m) for a label's object d metres from
        the direction's node, 2 m being ASKNAV's success radius): the best label's cosine with the object
        phrase (the words' text features averaged with the object query's attention, eq. 2's weights, so
        that it sharpens as W_O learns to read the object's words: "clothes hangers" as one phrase), and the
        best label's cosine with any single word. Label and word features come from the same text encoder,
        so the comparison is exact from the first update and holds for labels no training episode named.

        The paper scores actions on [v_t, c_t] (eq. 8) and leaves how the target's presence in a direction
        reaches the action open. :meth:`step` gives each score, repeated (as c_j is), to the moves in one
        block of the candidate features and to stop (here's) in another, so that "the target is here"
        and "the target is over there" can weigh differently. Without it the target reaches the action only
        through a mean of label embeddings (one label among twenty) and the pooled F^o_j (a convex mix
        whatever the match), and the labels seen from the neighbours in one room are the room's: AK trained
        on the paper's path, run without help on 100 val_unseen episodes, stopped in 73 % of them, at the
        goal in 1 %, and walked through a goal node without stopping in 9 %.
        """
        unit_labels = self.unit_labels
        weights = torch.softmax(object_scores, dim=-1)  # (B, T)
        phrase = torch.bmm(weights[:, None], unit)[:, 0]
        phrase = phrase / phrase.norm(dim=-1, keepdim=True).clamp(min=1e-8)
        tables = (phrase @ unit_labels.T, torch.matmul(unit, unit_labels.T).amax(1))  # (B, V) each
        labels = x.labels.clamp(min=0).flatten(1)  # (B, J·L)
        seen = (x.labels >= 0).flatten(1)
        assert x.distances is not None  # featurise gives them where the evidence is read
        # exp(−d / r), r = the success radius: 1 at the object, ~0 across a room; 0.5 where d is unknown
        near = torch.where(x.distances >= 0, torch.exp(-x.distances / ASKNAV_SUCCESS_RADIUS), 0.5)
        scores = []
        for table in tables:
            per = torch.gather(table, 1, labels).masked_fill(~seen, 0.0).view(x.labels.shape).clamp(min=0.0)
            scores += [per.amax(-1) * x.valid, (per * near).amax(-1) * x.valid]
        return torch.stack(scores, dim=-1)

    def _subgraph(self, classes: Tensor) -> Tensor:
        """``(B, M · (1 + n))`` external node ids: each class seen and its ``n`` strongest neighbours (-1 pads)."""
        table = self.neighbours[classes.clamp(min=0)]  # (B, M, n)
        ids = torch.cat([classes[..., None], table], dim=-1)
        ids = ids.masked_fill((classes < 0)[..., None], -1)
        return ids.flatten(1)
