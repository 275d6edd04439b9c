"""AZHP: the zone-aware hierarchical planner's network and its configuration (AZHP, CVPR 2023).

One module holds the parts the agent composes: node/instruction projections, the cross-attention
navigator (eq. 9), SZP (eqs. 6-7), GZS (eq. 8), SSM (eq. 10), the object-grounding head, and the two
critics of the hierarchical TD actor-critic (eqs. 1-4). Variants switch parts off for the ablation
(AZHP Table 4): ``base`` (single-step, global action space, no zones), ``heuristic`` (#1: high-level
action with the eq. 11 partition, heuristic selection and fixed-step switching), ``ssm`` (#2: + SSM),
``szp`` (#3: + learned SZP), ``full`` (#4: + GZS).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import torch
from torch import Tensor, nn

from kgnav.errors import ConfigError
from kgnav.graph.zones import AZHP_RATIO, AZHP_THR_D
from kgnav.nn.checkpoint import WEIGHTS, mark_complete, read_run, save_weights
from kgnav.systems.azhp.gzs import AZHP_DW, GoalZoneSelection
from kgnav.systems.azhp.navigator import ZoneNavigator
from kgnav.systems.azhp.ssm import AZHP_THR_S, StateSwitcher
from kgnav.systems.azhp.szp import SceneZonePartition

VARIANTS: dict[str, dict[str, Any]] = {
    "base": {"zones": False, "partition": "heuristic", "select": "heuristic", "switch": "fixed"},
    "heuristic": {"zones": True, "partition": "heuristic", "select": "heuristic", "switch": "fixed"},
    "ssm": {"zones": True, "partition": "heuristic", "select": "heuristic", "switch": "ssm"},
    "szp": {"zones": True, "partition": "learned", "select": "heuristic", "switch": "ssm"},
    "full": {"zones": True, "partition": "learned", "select": "learned", "switch": "ssm"},
}
"""AZHP Table 4 rows: Base-Net, #1, #2, #3, #4."""
Variant = Literal["base", "heuristic", "ssm", "szp", "full"]
OPTIONAL_PARTS = frozenset({"szp", "gzs", "ssm", "value_high"})
"""The parts a variant may not hold (see :class:`AZHPModel`)."""
"""A :data:`VARIANTS` name (a checked choice on the command line)."""

NODE_EXTRA = 11
"""Node inputs besides the label embedding: visited, frontier, current, Δx, Δy, Δz, distance, visit order,
label count, and the best and mean instruction match of the node's labels (cosine to any token)."""


@dataclass(frozen=True)
class AZHPConfig:
    """AZHP's numbers. Paper-fixed values cite the paper; the rest are CPU defaults (reported).

    Attributes:
        variant: One of :data:`VARIANTS`.
        ratio: Zone ratio of eq. 5 (0.3, AZHP Table 5a).
        thr_d: THR_d of eq. 6 in metres (6, AZHP Table 5b).
        thr_s: SSM threshold THR_S (eq. 10).
        switch_every: Steps per sub-goal with fixed-step switching (#1).
        dim: D_h (the paper's 768; 128 here for CPU).
        width: D_w (128, AZHP Sec. 4.2).
        layers: Cross-attention layers of the navigator.
        heads: Attention heads.
        text_dim: Size of the text encoder's embeddings (hashed, 256).
        lambda_zp: λ1 = 0.1 (AZHP eq. 15 / Sec. 4.2).
        lambda_zs: λ2 = 2.5.
        lambda_nav: λ3 = 2.
        gamma: Discount of the TD targets (eq. 1); honoured at both levels.
        lr: AdamW learning rate (the paper fine-tunes at 1e-5 from a pre-trained LXMERT; from scratch on
            CPU 3e-4).
        weight_decay: 0.01 (AZHP Sec. 4.2).
        batch: Episodes per update (8, AZHP Sec. 4.2).
        teacher_forcing: In the first phase, the probability of following the teacher instead of the agent's
            own choice (so that stopping and grounding are seen early); student forcing otherwise.
        aux_fraction: Share of the training budget with the auxiliary zone losses (curriculum, Sec. 3.5);
            hierarchical RL follows.
        rl_weight: Weight of the actor-critic losses in the second phase.
        move_to_centre: After a zone is selected, first move to its centre, as AZHP Sec. 3.3's text reads
            ("the agent navigates to the centre of the selected zone"). Off by default: the authors' code
            makes no such move — the zone only masks the global action logits — and the move costs
            decision steps (the agent then backtracks).
        ssm_label: SSM's training label (the paper states none): ``"authors"``, the authors' code's
            ``zone_judge_label`` — keep (0) when the zone selected on a fresh partition holds the teacher's
            next node, switch (1) otherwise.
        max_steps: Environment step limit (15 as DUET).
    """

    variant: Variant = "full"
    ratio: float = AZHP_RATIO
    thr_d: float = AZHP_THR_D
    thr_s: float = AZHP_THR_S
    switch_every: int = 3
    dim: int = 128
    width: int = AZHP_DW
    layers: int = 2
    heads: int = 4
    text_dim: int = 256
    lambda_zp: float = 0.1
    lambda_zs: float = 2.5
    lambda_nav: float = 2.0
    gamma: float = 0.9
    lr: float = 3e-4
    weight_decay: float = 0.01
    batch: int = 8
    teacher_forcing: float = 0.5
    aux_fraction: float = 0.5
    rl_weight: float = 0.2
    move_to_centre: bool = False
    ssm_label: str = "authors"
    max_steps: int = 15
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError("variant", self.variant, fix=f"use one of {sorted(VARIANTS)}")
        if not 0.0 <= self.thr_s <= 1.0:
            raise ConfigError("thr_s", self.thr_s, fix="THR_S lies in [0, 1]")
        if self.ssm_label != "authors":
            raise ConfigError(
                "ssm_label", self.ssm_label, fix="'authors' (the old 'grown' / 'core' labels never fired; retrain)"
            )
        if self.dim % self.heads:
            raise ConfigError("dim", self.dim, fix=f"dim must be a multiple of heads ({self.heads})")
        for name in ("dim", "width", "layers", "heads", "batch", "max_steps", "switch_every"):
            if getattr(self, name) < 1:
                raise ConfigError(name, getattr(self, name), fix="1 or more")
        for name, value, top in (("lr", self.lr, None), ("ratio", self.ratio, 1.0), ("thr_d", self.thr_d, None)):
            if not (math.isfinite(value) and value > 0 and (top is None or value <= top)):
                raise ConfigError(name, value, fix="a finite number above 0" + (f", at most {top:g}" if top else ""))
        if not 0.0 < self.gamma < 1.0:
            raise ConfigError("gamma", self.gamma, fix="a discount in (0, 1)")

    @property
    def parts(self) -> dict[str, Any]:
        """The variant's switches: zones, partition, select, switch."""
        return VARIANTS[self.variant]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready form."""
        return asdict(self)


class AZHPModel(nn.Module):
    """AZHP's network (see the module docstring).

    A variant holds only the parts it uses: SZP with the learned partition (``szp``, ``full``), GZS with
    the learned selection (``full``), SSM with the learned switch (``ssm``, ``szp``, ``full``) and the
    high-level critic wherever there are zones (every variant but ``base``). The others are ``None``, so no
    trainable parameter sits unused (a checkpoint from before, which held every part, loads without the
    unused ones: they never acted).

    Args:
        config: Sizes and switches.
    """

    def __init__(self, config: AZHPConfig) -> None:
        super().__init__()
        self.config = config
        d = config.dim
        self.node_in = nn.Sequential(nn.Linear(config.text_dim + NODE_EXTRA, d), nn.LayerNorm(d))
        self.token_in = nn.Sequential(nn.Linear(config.text_dim, d), nn.LayerNorm(d))
        self.navigator = ZoneNavigator(d, config.layers, config.heads)
        parts = config.parts
        self.szp = SceneZonePartition(d, config.thr_d) if parts["partition"] == "learned" else None
        self.gzs = GoalZoneSelection(d, config.width) if parts["select"] == "learned" else None
        self.ssm = StateSwitcher(d, config.width) if parts["switch"] == "ssm" else None
        self.object_in = nn.Linear(config.text_dim, d)
        self.value_low = nn.Sequential(nn.Linear(2 * d, d), nn.ReLU(), nn.Linear(d, 1))
        self.value_high = nn.Sequential(nn.Linear(2 * d, d), nn.ReLU(), nn.Linear(d, 1)) if parts["zones"] else None

    def encode_instruction(self, tokens: Tensor, token_mask: Tensor) -> tuple[Tensor, Tensor]:
        """Token features I ``(B, L, D)`` and the sentence feature Î ``(B, D)`` (masked mean)."""
        t = self.token_in(tokens)
        sentence = (t * token_mask[..., None]).sum(1) / token_mask.sum(1, keepdim=True).clamp(min=1)
        return t, sentence

    def encode_nodes(
        self,
        nodes: Tensor,
        node_mask: Tensor,
        tokens: Tensor,
        token_mask: Tensor,
        memory: Sequence[tuple[Tensor, Tensor]] | None = None,
    ) -> Tensor:
        """Node features H of G_t after the cross-modal layers, ``(B, N, D)``.

        ``memory``: see :meth:`ZoneNavigator.encode`.
        """
        return self.navigator.encode(nodes, node_mask, tokens, token_mask, memory, project=self.node_in)

    def value(self, head: nn.Module, h: Tensor, node_mask: Tensor, sentence: Tensor) -> Tensor:
        """A critic on the mean node feature and the sentence, ``(B,)``; its inputs detached.

        The critics learn their own heads only: the authors' ``rollout`` (``chengaopro/AZHP``,
        ``map_nav_src/models/vilmodel.py`` and both agents) feeds ``self.critic`` and ``self.critic_high``
        detached navigation states. Without it a critic's TD error, the largest loss of the RL phase (~55 %
        in full AZHP), trained the shared navigator.
        """
        pooled = (h * node_mask[..., None]).sum(1) / node_mask.sum(1, keepdim=True).clamp(min=1)
        out: Tensor = head(torch.cat([pooled.detach(), sentence.detach()], dim=-1))
        value: Tensor = out.squeeze(-1)
        return value

    def object_scores(self, labels: Tensor, sentence: Tensor, valid: Tensor) -> Tensor:
        """Grounding scores of the visible objects, ``(B, O)`` (−inf at empty slots)."""
        scores: Tensor = (self.object_in(labels) * sentence[:, None, :]).sum(-1)
        return scores.masked_fill(~valid, float("-inf"))


def load_model(checkpoint: str | Path, device: str = "cpu", allow_partial: bool = False) -> AZHPModel:
    """The AZHP model of a run folder (or its ``weights.safetensors``), on ``device``."""
    state = read_run(checkpoint, what="AZHP model", device=device, system="azhp", allow_partial=allow_partial)
    try:
        config = AZHPConfig(**state["config"])
    except (KeyError, TypeError):
        raise ConfigError("checkpoint", str(checkpoint), fix="a run folder of `kgnav train azhp`") from None
    model = AZHPModel(config)
    unused = OPTIONAL_PARTS - {name.split(".")[0] for name in model.state_dict()}
    weights = {k: v for k, v in state["model"].items() if k.split(".")[0] not in unused}  # they never acted
    model.load_state_dict(weights)
    return model.to(device)


def save_model(folder: str | Path, model: AZHPModel) -> Path:
    """Write ``model`` as a complete AZHP run folder (its weights and ``COMPLETE``); returns the folder.

    For a model built or trained outside ``kgnav train azhp`` (which writes the same files through the
    training loop): ``kgnav run --planner azhp --checkpoint FOLDER`` loads it.
    """
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    save_weights(path / WEIGHTS, model.state_dict(), {"system": "azhp", "config": model.config.to_dict()})
    mark_complete(path, {"system": "azhp"})
    return path
