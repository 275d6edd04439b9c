"""HSPNav's decision network (Sec. III-C-D): map encoder, graph transformer over the GSP, cross-attention, Q-map.

- **Map encoder** f^enc: the K + 1-channel local map (the completed one, m̂_t) through three stride-2
  convolutions to an (M/8) × (M/8) grid of d-dimensional tokens; the goal category's embedding is added to
  every token. ``goal_input`` says what else the encoder's first layer sees of the goal: ``"tiled"``, the
  authors' layout, the goal's one-hot tiled over the map as extra input channels (``HPNav_agent.py``'s
  ``embedding`` of the target, concatenated to the map before ``QNet``'s first convolution); ``"mask"``
  (the default), those channels and one more marking the local map's cells of the goal's own category, so
  the first convolution sees where the goal is before it mixes the 41 categories into d / 2 channels (our
  addition; the paper does not say where the target enters); ``"token"``, only the token embedding (the
  runs written before the option load as such). Measured on validation houses after 3,000 updates, the
  goal channels leave −GSP's SR where the tokens had it (docs/hspnav.md, "Directions tried"). Then ``map_blocks``
  (1) Transformer encoder layers over the tokens (4 heads, LayerNorm, residual): the paper's f^enc is
  SSCNav's CNN, whose bottleneck sees the whole map; three 3 × 3 stride-2 convolutions see 15 pixels
  (1.5 m at 0.1 m) per token, so without a global layer the Q of a pixel farther than that cannot see
  whether the robot's first 0.25 m towards it is blocked (measured: a −GSP policy trained so for 3,000
  updates moved 0.085 m a step, against random sub-goals' 0.22). ``map_blocks=0`` is that network
  (the checkpoints written before the option load as such).
- **Graph transformer** GT: node features (:func:`kgnav.graph.scene_graph.node_features`) projected to d,
  then ``graph_blocks`` (2) blocks of PyG's ``TransformerConv`` (4 heads, edge features [distance,
  relation weight, predicate embedding]) each with a residual and LayerNorm. With ``self_loops`` (the
  default) every node is also its own neighbour, with zero edge features, as GAT's layers add them: the
  GSP's nodes mostly have one neighbour or none, and attention over a single key is a softmax of one
  entry, so without the loop the query and key projections got no gradient at all (the can-learn meta
  test's gradient check). With ``log_counts`` (the default) an edge's Visual Genome relation count enters
  as log(1 + count): raw counts of 10-1,000 made the edge term of the attention logits a hundred times
  the nodes' (2.4 against 0.017 on the probe's graphs), so the softmax saturated and the key projection
  got a millionth of the decoder's gradient. The paper does not say how either enters; the runs written
  before these options load without them.
- **Cross-attention** (eqs. 3-4): map tokens are the queries, graph nodes the keys and values. Eq. 4 as
  printed applies the softmax after concatenating the heads' Q K^T / √d V; we read it as standard
  multi-head attention (softmax over the keys inside each head, then concatenation), which is what makes
  the heads attention. A learned "no object" key is appended to every graph, so an empty GSP (nothing
  seen yet) attends to it. H_t is added to the tokens (residual) and normalised.
- **Decoder**: three stride-2 transposed convolutions back to M × M and one Q-value per pixel (a
  sub-goal, :data:`kgnav.envs.objectnav` 's ``"subgoal"`` layout; the centre pixel stops).

``gsp=False`` removes the graph branch and the cross-attention: HSPNav's "−GSP" row (the SSCNav-like
baseline). The paper's local map is 128 × 128 at 0.05 m; ``map_size`` 64 (at 0.1 m) is the CPU
configuration the issue allows, recorded in every checkpoint.

Examples:
    >>> import torch
    >>> config = HSPNavConfig(classes=5, map_size=16, dim=16, node_dim=10, edge_dim=3, goals=2, goal_categories=(1, 4))
    >>> net = HSPNavNet(config)
    >>> q = net(torch.zeros(2, 6, 16, 16), torch.tensor([0, 1]), torch.zeros(3, 10),
    ...         torch.tensor([[0, 1], [1, 0]]), torch.zeros(2, 3), torch.tensor([0, 0, 1]))
    >>> q.shape
    torch.Size([2, 256])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor, nn
from torch_geometric.nn import TransformerConv
from torch_geometric.utils import add_self_loops, to_dense_batch

from kgnav.errors import ConfigError

__all__ = ["GOAL_INPUTS", "HSPNavConfig", "HSPNavNet"]

GOAL_INPUTS = ("mask", "tiled", "token")
"""How the goal enters the map encoder: tiled one-hot and the goal's cells, tiled one-hot, the tokens only."""


@dataclass(frozen=True)
class HSPNavConfig:
    """The network's sizes.

    Attributes:
        classes: K (the local map has K + 1 channels).
        map_size: M, the local map's side (the paper's 128; 64 on CPU); a multiple of 8.
        dim: d, token and node width.
        heads: Attention heads of the graph transformer and the cross-attention (4).
        graph_blocks: TransformerConv blocks (2).
        node_dim: Width of the input node features.
        edge_dim: Width of the edge features.
        goals: Goal categories (HSPNav's 7).
        gsp: With the graph branch (False: "−GSP").
        map_blocks: Self-attention layers over the map tokens (global context; 0: none).
        goal_input: ``"mask"``, ``"tiled"`` or ``"token"``: how the goal enters the encoder (module docstring).
        goal_categories: Each goal's channel among the K map categories (needed by ``"mask"``; the trainer
            fills it from the run's categories).
        self_loops: Each GSP node also attends to itself in the graph transformer (module docstring).
        log_counts: The edges' Visual Genome count enters as log(1 + count) (module docstring).
    """

    classes: int = 40
    map_size: int = 64
    dim: int = 64
    heads: int = 4
    graph_blocks: int = 2
    node_dim: int = 300 + 40 + 2 + 40
    edge_dim: int = 2 + 300
    goals: int = 7
    gsp: bool = True
    map_blocks: int = 1
    goal_input: Literal["mask", "tiled", "token"] = "mask"
    goal_categories: tuple[int, ...] = ()
    self_loops: bool = True
    log_counts: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "goal_categories", tuple(int(g) for g in self.goal_categories))  # JSON: a list
        if self.goal_input not in GOAL_INPUTS:
            raise ConfigError("goal_input", self.goal_input, fix=f"one of {', '.join(GOAL_INPUTS)}")
        if self.goal_categories and len(self.goal_categories) != self.goals:
            raise ConfigError("goal_categories", list(self.goal_categories), fix=f"one channel per goal ({self.goals})")
        if any(not 0 <= g < self.classes for g in self.goal_categories):
            raise ConfigError("goal_categories", list(self.goal_categories), fix=f"channels in [0, {self.classes})")
        if self.map_size % 8 or self.map_size < 8:
            raise ConfigError("map_size", self.map_size, fix="a multiple of 8 (the encoder halves it three times)")
        if self.dim % self.heads:
            raise ConfigError("dim", self.dim, fix=f"a multiple of the {self.heads} heads")


class HSPNavNet(nn.Module):
    """Q-values of every local-map pixel; see the module docstring."""

    def __init__(self, config: HSPNavConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or HSPNavConfig()
        d = c.dim
        if c.goal_input == "mask" and not c.goal_categories:
            raise ConfigError("goal_categories", [], fix="each goal's map channel, or goal_input 'tiled' / 'token'")
        extra = {"token": 0, "tiled": c.goals, "mask": c.goals + 1}[c.goal_input]
        self.goal_channel: Tensor
        self.register_buffer("goal_channel", torch.tensor(c.goal_categories or (0,) * c.goals), persistent=False)
        self.encoder = nn.Sequential(
            nn.Conv2d(c.classes + 1 + extra, d // 2, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(d // 2, d, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(d, d, 3, stride=2, padding=1),
            nn.ReLU(),
        )
        side = c.map_size // 8
        self.position = nn.Parameter(torch.zeros(1, side * side, d))
        if c.map_blocks:
            nn.init.normal_(self.position, std=0.02)  # self-attention needs to tell the tokens apart
        self.goal = nn.Embedding(c.goals, d)
        self.context = nn.ModuleList(
            nn.TransformerEncoderLayer(d, c.heads, dim_feedforward=2 * d, dropout=0.0, batch_first=True)
            for _ in range(c.map_blocks)
        )
        if c.gsp:
            self.node_in = nn.Linear(c.node_dim, d)
            self.blocks = nn.ModuleList(
                TransformerConv(d, d // c.heads, heads=c.heads, edge_dim=c.edge_dim) for _ in range(c.graph_blocks)
            )
            self.norms = nn.ModuleList(nn.LayerNorm(d) for _ in range(c.graph_blocks))
            self.null = nn.Parameter(torch.zeros(1, 1, d))
            self.cross = nn.MultiheadAttention(d, c.heads, batch_first=True)
            self.cross_norm = nn.LayerNorm(d)
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(d, d, 4, stride=2, padding=1),
            nn.ReLU(),
            nn.ConvTranspose2d(d, d // 2, 4, stride=2, padding=1),
            nn.ReLU(),
            nn.ConvTranspose2d(d // 2, 1, 4, stride=2, padding=1),
        )

    def forward(
        self,
        local: Tensor,
        goal: Tensor,
        x: Tensor | None = None,
        edge_index: Tensor | None = None,
        edge_attr: Tensor | None = None,
        batch: Tensor | None = None,
    ) -> Tensor:
        """``(B, M · M)`` Q-values of a ``(B, K + 1, M, M)`` local map, the goals and the batched GSPs.

        ``x`` (nodes × node_dim), ``edge_index`` (2 × E), ``edge_attr`` (E × edge_dim) and ``batch`` (the
        sample of each node) are the GSPs of the batch in PyG's form; ignored when ``gsp`` is off.
        """
        c = self.config
        b = local.shape[0]
        feat = self.encoder(self._with_goal(local, goal))  # (B, d, M/8, M/8)
        side = feat.shape[-1]
        tokens = feat.flatten(2).transpose(1, 2) + self.position + self.goal(goal)[:, None, :]
        for layer in self.context:
            tokens = layer(tokens)
        if c.gsp:
            keys = self.null.expand(b, 1, -1)
            mask = torch.zeros(b, 1, dtype=torch.bool, device=local.device)
            if x is not None and x.shape[0] > 0:
                assert edge_index is not None and edge_attr is not None and batch is not None
                h = self.node_in(x)
                if c.log_counts:  # [distance, count, predicate embedding]: the count to log(1 + count)
                    edge_attr = torch.cat([edge_attr[:, :1], torch.log1p(edge_attr[:, 1:2]), edge_attr[:, 2:]], 1)
                if c.self_loops:
                    edge_index, edge_attr = add_self_loops(edge_index, edge_attr, fill_value=0.0, num_nodes=h.shape[0])
                for conv, norm in zip(self.blocks, self.norms, strict=True):
                    h = norm(h + conv(h, edge_index, edge_attr))
                dense, present = to_dense_batch(h, batch, batch_size=b)
                keys = torch.cat([keys, dense], dim=1)
                mask = torch.cat([mask, ~present], dim=1)
            attended, _ = self.cross(tokens, keys, keys, key_padding_mask=mask, need_weights=False)
            tokens = self.cross_norm(tokens + attended)
        grid = tokens.transpose(1, 2).reshape(b, c.dim, side, side)
        q: Tensor = self.decoder(grid).flatten(1)
        return q

    @torch.no_grad()
    def start_at(self, value: float) -> None:
        """Set the Q-map's output bias to ``value``: every pixel's Q starts at that level.

        Adam moves a parameter by about the learning rate a step, so a Q-map started at 0 spends thousands
        of updates reaching returns of ~10 (HSPNav's +10 success), and while it climbs the mean's error
        dominates the clipped gradient and the pixels' ranking learns nothing (measured on the can-learn
        probe's 1,200 teacher states: 29 % of greedy pixels within 45° of the teacher's best, 0.12 value
        regret; started at the values' mean, 75 % and 0.02 with :func:`teacher_q_loss`'s ``"distill"``).
        """
        last = self.decoder[-1]
        assert isinstance(last, nn.ConvTranspose2d) and last.bias is not None
        last.bias.fill_(value)

    def _with_goal(self, local: Tensor, goal: Tensor) -> Tensor:
        """The encoder's input: the map, and the goal channels of ``goal_input``."""
        c = self.config
        if c.goal_input == "token":
            return local
        b, _, m, _ = local.shape
        tiled = nn.functional.one_hot(goal, c.goals).to(local.dtype)[:, :, None, None].expand(b, c.goals, m, m)
        parts = [local, tiled]
        if c.goal_input == "mask":
            index = self.goal_channel[goal][:, None, None, None].expand(b, 1, m, m)
            parts.append(local.gather(1, index))  # the goal category's channel: 1 on its cells
        return torch.cat(parts, dim=1)
