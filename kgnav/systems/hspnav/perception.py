"""What the HSPNav agent sees at each step: the local map (LSP) and the object graph (GSP), from one frame.

:class:`HSPNavPerception` keeps an episode's global semantic map over the 40 completion categories
(:class:`~kgnav.envs.completion.CompletionCategories`; each pixel's top-1 label is mapped to its category
with its confidence — our reading where several top-3 labels fall in one category), and after each frame
gives an :class:`HSPNavState`:

- ``local``: the egocentric crop (128 × 128 at 0.05 m, SMCN's input), completed by a trained SMCN where one
  is given (its prediction on unobserved cells, the observation elsewhere), then pooled 2 × 2 to the
  Q-map's M × M at 0.1 m (the CPU configuration), as category ids with K = unknown;
- the GSP of the global map's top labels (:func:`~kgnav.graph.scene_graph.build_scene_graph`: Visual Genome
  relations through our categories when the shared files are there, none otherwise) with HSPNav's node
  features, centres and contours turned into the robot's frame (ahead, left), and edge features whose
  predicate embedding is a hashed 300-d vector (the paper's BERT embeddings of predicates are not shipped);
- ``goal_seen``: the goal category in view (at least :data:`STOP_PIXELS` of this frame's pixels) and on
  the map within :data:`STOP_REACH` of the robot — the success rule (within 1.0 m, in view) read from
  what the agent has seen. The authors' agent stops by such a check (``HPNav_agent.py``'s stop checker)
  rather than by a learned action. An earlier reading, goal pixels at a ray depth within 1 m beyond the
  camera's 0.5 m minimum range, fired 1.1-1.5 m from the objects: none of its stops succeeded, even on
  true labels.

The map spans ``extent`` metres around the start (40 m), so no env internals are needed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor

from kgnav.envs.completion import CompletionCategories
from kgnav.errors import ConfigError, DataNotFound
from kgnav.goals import GOALS
from kgnav.graph.scene_graph import GSP_D_MAX_CODE, SceneGraph, build_scene_graph, node_features
from kgnav.graph.semantic_map import Camera, SemanticMap, pixel_offset
from kgnav.knowledge.hspnav import EMBEDDING_DIM, CategoryEmbedding, hashed_embedding

__all__ = [
    "BlockedDirections",
    "HSPNavPerception",
    "HSPNavState",
    "batch_states",
    "centre_pixel",
    "gsp_arrays",
    "hspnav_knowledge",
    "masked_q",
    "random_subgoal",
]

STOP_DISTANCE = 1.0
"""HSPNav Sec. III-A: success within 1.0 m of the goal; the stop check uses the same distance."""
STOP_REACH = STOP_DISTANCE - 0.05
"""A goal cell of the map this close (one 0.05 m cell inside the success radius) puts the goal's footprint
within 1.0 m."""
STOP_PIXELS = 40
"""Goal pixels in range that fire the stop check (0.2 % of a 160 × 120 frame): stray mislabelled pixels
of the segmentation noise must not stop an episode."""


@dataclass
class HSPNavState:
    """One step's input to the network: local category map, goal, GSP arrays; and the stop check."""

    local: NDArray[np.uint8]
    goal: int
    x: NDArray[np.float32]
    edge_index: NDArray[np.int64]
    edge_attr: NDArray[np.float32]
    goal_seen: bool = False
    nodes: int = field(init=False)

    def __post_init__(self) -> None:
        self.nodes = int(self.x.shape[0])

    def same_input(self, other: HSPNavState) -> bool:
        """Whether the network reads the same input from both states (so it answers the same)."""
        return (
            self.goal == other.goal
            and np.array_equal(self.local, other.local)
            and self.x.shape == other.x.shape
            and np.array_equal(self.x, other.x)
            and self.edge_index.shape == other.edge_index.shape
            and np.array_equal(self.edge_index, other.edge_index)
            and np.array_equal(self.edge_attr, other.edge_attr)
        )


class HSPNavPerception:
    """See the module docstring.

    Args:
        categories: The 40 map categories.
        vocabulary: The env's label names (``info["task"].vocabulary.labels``: floor, wall, classes).
        map_size: M, the Q-map's side (64: 0.1 m cells over 6.4 m).
        completion: A trained SMCN (``None``: the observed map as it is).
        relations: Visual Genome counts (``{}``: a GSP without edges).
        encoding: HSPNav's category embeddings (``None``: hashed vectors).
        d_max: Largest centre distance of a GSP edge (the authors' 5.0 m by default).
        camera: The env's camera.
        extent: Side of the global map (m).
        gsp: Build the GSP each step (``False`` for a "−GSP" network, which never reads it: an empty graph).
        top_k: Labels per pixel fused into the map: 1, the segmenter's top label (the runs before the
            option), or its top 3 with their confidences (Alg. 1 fuses the distribution; the map keeps 3).
    """

    def __init__(
        self,
        categories: CompletionCategories,
        vocabulary: tuple[str, ...],
        map_size: int = 64,
        completion: Any = None,
        relations: dict[str, Any] | None = None,
        encoding: dict[str, NDArray[np.float32]] | None = None,
        d_max: float = GSP_D_MAX_CODE,
        camera: Camera | None = None,
        extent: float = 40.0,
        gsp: bool = True,
        top_k: int = 1,
    ) -> None:
        if top_k not in (1, 2, 3):
            raise ConfigError("top_k", top_k, fix="1, 2 or 3 labels per pixel (the segmenter gives 3)")
        self.top_k = top_k
        self.categories, self.map_size, self.completion, self.gsp = categories, map_size, completion, gsp
        self.lookup = categories.lookup(vocabulary[2:]).astype(np.int16)
        self.relations = relations or {}
        self.embed = CategoryEmbedding(encoding)
        self.aliases = {n: self.embed.relation_name(n) for n in categories.names}
        self.d_max, self.camera, self.extent = d_max, camera or Camera(), extent
        self.k = len(categories.names)
        self.goal_ids = [categories.names.index(name) for name in GOALS]  # each goal is a category
        self.map: SemanticMap | None = None
        self.goal = 0
        # the last GSP with the top-label map it was built from: a step that leaves the map's labels as they
        # were (about half the steps of a learned policy's evaluation: blocked moves, frames that change only
        # confidences) reuses it; only its turn into the robot's frame is redone
        self._scene: tuple[NDArray[np.int16], SceneGraph] | None = None

    def reset(self, pose: tuple[float, float, float], goal: int) -> None:
        """A new episode starting at ``pose`` towards goal category ``goal``."""
        cells = math.ceil(self.extent / 0.05)
        origin = (pose[0] - self.extent / 2, pose[1] - self.extent / 2)
        self.map = SemanticMap((cells, cells), origin, 0.05, classes=self.k, camera=self.camera)
        self.goal = int(goal)
        self._scene = None

    def observe(self, obs: dict[str, Any]) -> HSPNavState:
        """Fuse one frame and build the step's state."""
        if self.map is None:
            self.reset(tuple(float(v) for v in obs["pose"]), int(obs["goal"]))  # type: ignore[arg-type]
        m = self.map
        assert m is not None
        pose = (float(obs["pose"][0]), float(obs["pose"][1]), float(obs["pose"][2]))
        top = obs["semantic_top3"][..., 0]
        labels = np.full((*top.shape, 3), -1, np.int16)
        conf = np.zeros((*top.shape, 3), np.float32)
        seen = top >= 0
        for k in range(self.top_k):  # the segmenter's k-th label in HSPNav's categories, and its confidence
            raw = obs["semantic_top3"][..., k]
            ok = raw >= 0
            labels[..., k] = np.where(ok, self.lookup[np.clip(raw, 0, None)], -1)
            conf[..., k] = np.where(ok, obs["semantic_conf"][..., k], 0.0)
            for j in range(k):  # two labels of one category: one slot with their confidence summed
                same = ok & (labels[..., k] == labels[..., j])
                conf[..., j] += np.where(same, conf[..., k], 0.0)
                labels[..., k] = np.where(same, -1, labels[..., k])
                conf[..., k] = np.where(same, 0.0, conf[..., k])
        depth = obs["depth"][..., 0]
        m.integrate(depth, labels, conf, pose)
        if self.completion is None:  # the same ids as `_local` of the crop, without building the crop
            local = m.pooled_ids(pose, 2 * self.map_size)
        else:
            local = self._local(m.crop(pose, 2 * self.map_size))
        goal_seen = int((labels[..., 0][seen] == self.goal_ids[self.goal]).sum()) >= STOP_PIXELS and self._near(pose)
        x, edge_index, edge_attr = self._graph(m, pose) if self.gsp else self._graph(None, pose)
        return HSPNavState(local, self.goal, x, edge_index, edge_attr, goal_seen)

    def _near(self, pose: tuple[float, float, float]) -> bool:
        """Whether a goal cell of the map lies within :data:`STOP_REACH` of the robot."""
        m = self.map
        assert m is not None
        reach = math.ceil(STOP_REACH / m.resolution)
        row = int((pose[1] - m.origin[1]) // m.resolution)
        col = int((pose[0] - m.origin[0]) // m.resolution)
        r0, c0 = max(0, row - reach), max(0, col - reach)
        window = (slice(r0, row + reach + 1), slice(c0, col + reach + 1))
        goal = m.observed[window] & (m.labels[window][..., 0] == self.goal_ids[self.goal])
        if not goal.any():
            return False
        rows, cols = np.nonzero(goal)
        dx = m.origin[0] + (c0 + cols + 0.5) * m.resolution - pose[0]
        dy = m.origin[1] + (r0 + rows + 0.5) * m.resolution - pose[1]
        return bool((np.hypot(dx, dy) <= STOP_REACH).any())

    def _local(self, crop: NDArray[np.float32]) -> NDArray[np.uint8]:
        """``(K + 1, 2M, 2M)`` crop → completed (if a network is given) → ``(M, M)`` category ids, K unknown."""
        k = self.k
        observed = crop[k] < 0.5
        if self.completion is not None:
            with torch.no_grad():
                ids = np.where(observed, crop[:k].argmax(0), k)
                x = F.one_hot(torch.from_numpy(ids).long(), k + 1).permute(2, 0, 1)[None].float()
                probs = torch.softmax(self.completion(x), dim=1)[0].numpy()
            full = np.concatenate([np.where(observed, crop[:k], probs), np.zeros_like(crop[k:])], axis=0)
        else:
            full = crop
        # 2 x 2 average pooling, as four strided sums (6x faster than a mean over reshaped axes; same argmax)
        pooled = full[:, 0::2, 0::2] + full[:, 1::2, 0::2] + full[:, 0::2, 1::2] + full[:, 1::2, 1::2]
        out: NDArray[np.uint8] = pooled.argmax(0).astype(np.uint8)
        return out

    def _graph(
        self, m: SemanticMap | None, pose: tuple[float, float, float]
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.float32]]:
        """The GSP of the map so far (``m=None``: the empty graph)."""
        if m is None:
            return gsp_arrays(
                np.full((1, 1), -1, np.int16), self.categories.names, {}, {}, self.embed, 0.05, (0.0, 0.0), pose
            )
        top = np.where(m.observed, m.labels[..., 0], -1).astype(np.int16)
        if self._scene is None or not np.array_equal(self._scene[0], top):
            self._scene = (
                top,
                scene_graph(
                    top, self.categories.names, self.relations, self.aliases, m.resolution, m.origin, self.d_max
                ),
            )
        return graph_arrays(self._scene[1], self.categories.names, self.embed, pose)


def scene_graph(
    top: NDArray[np.integer],
    names: Sequence[str],
    relations: dict[str, Any],
    aliases: dict[str, str],
    resolution: float,
    origin: tuple[float, float],
    d_max: float = GSP_D_MAX_CODE,
) -> SceneGraph:
    """The GSP of a top-label map (``-1`` unknown) in world coordinates (HSPNav Sec. III-C)."""
    return build_scene_graph(
        top,
        names,
        relations,
        resolution=resolution,
        origin=origin,
        d_max=d_max,
        ignore=(0, 1),
        aliases=aliases,
        embed=lambda p: hashed_embedding("predicate " + p, EMBEDDING_DIM),
    )


def gsp_arrays(
    top: NDArray[np.integer],
    names: Sequence[str],
    relations: dict[str, Any],
    aliases: dict[str, str],
    embed: CategoryEmbedding,
    resolution: float,
    origin: tuple[float, float],
    pose: tuple[float, float, float],
    d_max: float = GSP_D_MAX_CODE,
) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.float32]]:
    """The GSP of a top-label map (``-1`` unknown) as network inputs.

    Node features in the robot's frame (ahead, left), edges, edge features (hashed predicate embeddings).
    """
    return graph_arrays(scene_graph(top, names, relations, aliases, resolution, origin, d_max), names, embed, pose)


def graph_arrays(
    g: SceneGraph, names: Sequence[str], embed: CategoryEmbedding, pose: tuple[float, float, float]
) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.float32]]:
    """A world-frame GSP as network inputs in the robot's frame at ``pose`` (``g`` is left as it is)."""
    if g.num_nodes == 0:
        width = EMBEDDING_DIM + len(names) + 2 + 2 * g.contours.shape[1]
        none = np.zeros((0, 2 + EMBEDDING_DIM), np.float32)
        return np.zeros((0, width), np.float32), np.zeros((2, 0), np.int64), none
    c, s = math.cos(pose[2]), math.sin(pose[2])
    turn = np.array([[c, -s], [s, c]])  # a world offset @ turn = (ahead, left) of the robot
    g = replace(
        g,
        centres=(g.centres - np.array(pose[:2])) @ turn + np.array(pose[:2]),
        contours=(g.contours - np.array(pose[:2])) @ turn + np.array(pose[:2]),
    )
    x = node_features(g, names, embed, relative_to=(pose[0], pose[1]))
    attr = g.edge_attr if g.edges.shape[1] else np.zeros((0, 2 + EMBEDDING_DIM), np.float32)
    return x, g.edges, attr


def batch_states(states: list[HSPNavState], classes: int, device: str) -> dict[str, Tensor]:
    """The network's inputs for a list of states: one-hot local maps, goals, PyG-style batched graphs."""
    local = torch.from_numpy(np.stack([s.local for s in states])).to(device).long()
    # F.one_hot(local, classes + 1).permute(0, 3, 1, 2).float(), value for value and stride for stride (so the
    # network computes bit for bit the same), without its int64 intermediate: 2.5x faster at a batch of 16
    one_hot = torch.zeros((*local.shape, classes + 1), device=device).scatter_(3, local[..., None], 1.0)
    one_hot = one_hot.permute(0, 3, 1, 2)
    goal = torch.tensor([s.goal for s in states], device=device)
    xs, edges, attrs, owner, offset = [], [], [], [], 0
    for k, s in enumerate(states):
        xs.append(s.x)
        edges.append(s.edge_index + offset)
        attrs.append(s.edge_attr)
        owner.append(np.full(s.nodes, k, np.int64))
        offset += s.nodes
    return {
        "local": one_hot,
        "goal": goal,
        "x": torch.from_numpy(np.concatenate(xs)).to(device),
        "edge_index": torch.from_numpy(np.concatenate(edges, axis=1)).to(device),
        "edge_attr": torch.from_numpy(np.concatenate(attrs)).to(device),
        "batch": torch.from_numpy(np.concatenate(owner)).to(device),
    }


def centre_pixel(m: int) -> int:
    """The robot's own pixel of an M × M local map (row-major): "no move", the subgoal layout's stop."""
    return (m // 2) * m + m // 2


def masked_q(q: Tensor, m: int) -> Tensor:
    """Q with the centre pixel (no move) excluded from argmax."""
    out = q.clone()
    out[:, centre_pixel(m)] = -torch.inf
    return out


def random_subgoal(rng: np.random.Generator, m: int) -> int:
    """A uniformly random pixel of the M × M local map other than the centre (the ε-greedy draw)."""
    action = int(rng.integers(m * m - 1))
    return action + int(action >= centre_pixel(m))


BLOCKED_STEP = 0.125
"""A move shorter than this got nowhere: the env's collision rule (HSPNav eq. 2's collision penalty)."""
BLOCKED_HALF_ANGLE = math.pi / 8
"""Sub-goal pixels within this angle of a blocked direction are skipped (our choice: 45° in all)."""


class BlockedDirections:
    """Sub-goal directions that got nowhere from where the robot stands, skipped until it moves again.

    A greedy policy is a function of its state, and a move into an obstacle leaves the state as it was (the
    robot faces the same way, on the same map), so the same pixel wins again: measured on validation
    episodes, a trained −GSP policy stood still for the last 450 of its 500 steps. :meth:`choose` therefore
    skips the pixels within :data:`BLOCKED_HALF_ANGLE` of every direction that moved the robot less than
    :data:`BLOCKED_STEP` since its last real move — the sub-goal counterpart of the frontier explorer's
    marking the cell ahead blocked when a move gets nowhere. Only the choice changes; the Q-map does not.

    Args:
        m: The local map's side M.
    """

    def __init__(self, m: int) -> None:
        ahead, right = pixel_offset(*np.divmod(np.arange(m * m), m), m)
        self.angle = np.arctan2(-right, ahead)  # each pixel's direction from the heading (left positive)
        self.blocked: list[float] = []
        self._last: tuple[tuple[float, float, float], int] | None = None

    def reset(self) -> None:
        """A new episode."""
        self.blocked, self._last = [], None

    def choose(self, q: Tensor, pose: tuple[float, float, float]) -> int:
        """The best pixel of a ``(M · M,)`` masked Q-map (:func:`masked_q`) not in a blocked direction."""
        self._see(pose)
        if self.blocked:
            world = pose[2] + self.angle
            off = np.zeros(world.shape, bool)
            for b in self.blocked:
                off |= np.abs((world - b + np.pi) % (2 * np.pi) - np.pi) < BLOCKED_HALF_ANGLE
            if not off.all():
                q = q.clone()
                q[torch.from_numpy(off).to(q.device)] = -torch.inf
        action = int(q.argmax())
        self._last = (pose, action)
        return action

    def _see(self, pose: tuple[float, float, float]) -> None:
        """Record whether the last chosen move got anywhere."""
        if self._last is None:
            return
        (x, y, theta), action = self._last
        if math.hypot(pose[0] - x, pose[1] - y) >= BLOCKED_STEP:
            self.blocked = []
        else:
            self.blocked.append(float(theta + self.angle[action]))
        self._last = None


def hspnav_knowledge() -> tuple[dict[str, Any], dict[str, Any] | None]:
    """HSPNav's relation counts and embeddings when the shared files are there (else none: recorded)."""
    from kgnav.knowledge.hspnav import read_object_encoding, read_relations

    try:
        return read_relations(), read_object_encoding()
    except DataNotFound:
        return {}, None
