"""What AKCR-AH's model reads: its knowledge, one step's observation, the episode's memory bank (numpy)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from torch import Tensor

__all__ = ["KnowledgeInputs", "Memory", "StepInputs", "Visits"]


@dataclass
class KnowledgeInputs:
    """What the model is built from: vocabularies, graphs and fixed text features (numpy; see :mod:`.agent`).

    Attributes:
        labels: The environment's object labels (``observation["labels"]`` ids index them).
        rooms: Room types (``observation["room"]`` ids).
        label_features: ``(V, F)`` text embeddings of the labels.
        label_classes: ``(V,)`` each label's detector class (``-1``: unmapped).
        node_features: ``(N_E, F)`` text embeddings of the external graph's nodes.
        external: ``(N_E, N_E)`` normalised Â_E (scipy sparse).
        internal: ``(C, C)`` normalised initial A_I.
        room_transitions: ``(R, R)`` initial A_R (row-normalised room-to-room transitions).
        token_dim: Size of the instruction's token embeddings.
    """

    labels: tuple[str, ...]
    rooms: tuple[str, ...]
    label_features: NDArray[np.float32]
    label_classes: NDArray[np.int64]
    node_features: NDArray[np.float32]
    external: Any
    internal: NDArray[np.float32]
    room_transitions: NDArray[np.float64]
    token_dim: int


@dataclass
class StepInputs:
    """One step's batched tensors (:meth:`~kgnav.systems.akcr.model.AKCRModel.featurise`).

    Attributes:
        labels: ``(B, J, L)`` label ids seen in each direction (J = D' neighbours + here; ``-1`` pads).
        geometry: ``(B, J, GEOMETRY)``.
        valid: ``(B, J)`` direction exists.
        classes: ``(B, M)`` the union of the classes seen (``-1`` pads).
        member: ``(B, J, M)`` class m is seen in direction j.
        seen: ``(B, U)`` the union of the labels seen (``-1`` pads).
        seen_member: ``(B, J, U)`` label u is seen in direction j.
        bag: ``(B, J, V)`` label counts per direction.
        degree: D', the neighbour slots kept (the batch's largest degree).
        mask: ``(B, A)`` the env's action mask.
        distances: ``(B, J, L)`` metres from the direction's node to each label's object (``-1``: unknown);
            only where the model reads the target evidence.
    """

    labels: Tensor
    geometry: Tensor
    valid: Tensor
    classes: Tensor
    member: Tensor
    seen: Tensor
    seen_member: Tensor
    bag: Tensor
    degree: int
    mask: Tensor
    distances: Tensor | None = None


def _union(ids: NDArray[np.int64], cap: int) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Per row of ``ids (B, J, L)``: the distinct ids ``(B, U)`` and whether direction j holds id u ``(B, J, U)``.

    At most ``cap`` ids per row; ``-1`` pads.
    """
    rows = [np.unique(r[r >= 0])[:cap] for r in ids.reshape(ids.shape[0], -1)]
    u = max(1, max(r.size for r in rows))
    union = np.full((ids.shape[0], u), -1, np.int64)
    for i, r in enumerate(rows):
        union[i, : r.size] = r
    member = (ids[..., None] == union[:, None, None, :]).any(axis=2) & (union[:, None, :] >= 0)
    return union, member


class Memory:
    """The memory bank M of a batch: each decoder layer's inputs so far (causal key/value cache).

    In lock-step training every row is at the same step (``steps``). A slot agent's rows start at different
    times (``kgnav run --lockstep``): then ``valid (B, T)`` says which cached entries are the row's own
    episode and ``row_steps (B,)`` is each row's step. Attention over the bank has no positions, so a row's
    entries need not be contiguous: masking the others gives the row's one-at-a-time result.
    """

    def __init__(self) -> None:
        self.layers: list[Tensor | None] = []
        self.steps = 0
        self.lstm: tuple[Tensor, Tensor] | None = None
        self.valid: Tensor | None = None
        self.row_steps: Tensor | None = None

    def step_index(self, batch: int, device: Any) -> Tensor:
        """Each row's step ``(B,)`` (the step embedding's index)."""
        if self.row_steps is not None:
            return self.row_steps
        import torch

        return torch.full((batch,), self.steps, dtype=torch.long, device=device)

    def select(self, rows: Tensor) -> Memory:
        """The bank of a subset of the batch (episodes still running)."""
        out = Memory()
        out.layers = [None if x is None else x[rows] for x in self.layers]
        out.steps = self.steps
        out.lstm = None if self.lstm is None else (self.lstm[0][rows], self.lstm[1][rows])
        out.valid = None if self.valid is None else self.valid[rows]
        out.row_steps = None if self.row_steps is None else self.row_steps[rows]
        return out


class Visits:
    """Where each episode of a batch has been: arrivals per node and the node it came from (its own walk).

    The policy's own record of its trajectory, kept per row (or slot) beside the network's memory:
    :meth:`see` counts an observation's node as one arrival when the agent moved there (a stay or a
    refused move is not one) and returns the observation with ``"arrivals"`` (times at each neighbour, and
    ``"here_before"``, earlier arrivals here) and ``"came_from"`` (the node of the last move, -1 at the
    start) added, which :meth:`AKCRModel.featurise` reads when the config asks (``revisits``). The env's
    ``observation["visited"]`` says only whether a node was ever entered; "here" is then always visited,
    so a policy cannot tell a first arrival from a return to a node it left the wrong way.
    """

    def __init__(self) -> None:
        self.rows: dict[int, tuple[dict[int, int], list[int]]] = {}

    def reset(self, row: int) -> None:
        """Forget ``row``'s walk (a new episode there)."""
        self.rows.pop(row, None)

    def see(self, row: int, obs: dict[str, Any]) -> dict[str, Any]:
        """``obs`` (a shallow copy) with ``row``'s arrivals and where it came from, after counting this node."""
        counts, walk = self.rows.setdefault(row, ({}, []))
        node = int(obs["node"])
        if not walk or walk[-1] != node:
            walk.append(node)
            counts[node] = counts.get(node, 0) + 1
        nbrs = obs["neighbours"]
        arrivals = np.array([counts.get(int(v), 0) if v >= 0 else 0 for v in nbrs.tolist()], np.float32)
        came_from = walk[-2] if len(walk) > 1 else -1
        return {**obs, "arrivals": arrivals, "here_before": counts[node] - 1, "came_from": came_from}
