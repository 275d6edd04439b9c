"""Priors derived from triples: the matrices kgnav's four systems use, with their label vocabularies.

- :func:`object_room_prior`: P(room | object) and P(object | room) from ``AtLocation``-style facts,
  Laplace-smoothed (kgnav's knowledge-guided planners; AKCR-AH's room reasoning).
- :func:`object_relations`: object-object relation counts; HSPNav connects two objects of its global
  scene prior when a relation's count is greater than 3 (HSPNav Sec. III-C, :data:`HSPNAV_MIN_COUNT`).
- :func:`room_transitions`: the room-to-room matrix A_R from any iterable of room adjacencies
  (counts, Laplace smoothing, row-normalised), fed by procedural or real houses (AKCR-AH Sec. 3.3).

Examples:
    >>> from kgnav.knowledge import default_knowledge
    >>> prior = object_room_prior(default_knowledge(), rooms=["kitchen", "bedroom", "bathroom"])
    >>> prior.rooms[int(prior.room_given_object("pillow").argmax())]
    'bedroom'
    >>> a = room_transitions([[("kitchen", "hall"), ("hall", "bedroom")]], rooms=["kitchen", "hall", "bedroom"])
    >>> a.matrix.sum(axis=1).round(6).tolist()
    [1.0, 1.0, 1.0]
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from kgnav.errors import ConfigError, NodeNotFound
from kgnav.knowledge.store import KnowledgeGraph

__all__ = [
    "HSPNAV_MIN_COUNT",
    "LOCATION_RELATIONS",
    "ObjectRelations",
    "ObjectRoomPrior",
    "RoomTransitions",
    "laplace_rows",
    "object_relations",
    "object_room_prior",
    "room_transitions",
]

LOCATION_RELATIONS = ("AtLocation", "locatedAt", "LocatedNear", "in")
HSPNAV_MIN_COUNT = 3
"""HSPNav Sec. III-C: objects are connected when a Visual Genome relation count is greater than 3."""

F = NDArray[np.float64]


@dataclass
class ObjectRoomPrior:
    """Object-room co-location weights and their smoothed conditionals.

    Attributes:
        objects: Object vocabulary (rows).
        rooms: Room vocabulary (columns).
        counts: ``(O, R)`` summed fact weights.
        alpha: Laplace smoothing added to every cell.
    """

    objects: list[str]
    rooms: list[str]
    counts: F
    alpha: float

    @property
    def p_room_given_object(self) -> F:
        """``(O, R)``: (counts + α) / row sums: P(room | object)."""
        return laplace_rows(self.counts, self.alpha)

    @property
    def p_object_given_room(self) -> F:
        """``(R, O)``: (countsᵀ + α) / row sums: P(object | room)."""
        return laplace_rows(self.counts.T, self.alpha)

    def room_given_object(self, obj: str) -> F:
        """P(room | ``obj``) over :attr:`rooms`."""
        try:
            row: F = self.p_room_given_object[self.objects.index(obj)]
            return row
        except ValueError:
            raise NodeNotFound(obj, where="the prior's objects", fix="use a label in prior.objects") from None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready form: vocabularies, counts and P(room | object)."""
        return {
            "objects": self.objects,
            "rooms": self.rooms,
            "alpha": self.alpha,
            "counts": self.counts.tolist(),
            "p_room_given_object": self.p_room_given_object.tolist(),
        }


def laplace_rows(counts: F, alpha: float) -> F:
    """Additive (Laplace) smoothing then row normalisation: (c_ij + α) / Σ_j (c_ij + α).

    A row that is all zero with α = 0 stays zero (no evidence, no smoothing).
    """
    smoothed = counts + alpha
    sums = smoothed.sum(axis=1, keepdims=True)
    out: F = np.divide(smoothed, sums, out=np.zeros_like(smoothed), where=sums > 0)
    return out


def _ids(kg: KnowledgeGraph, names: Iterable[str]) -> tuple[list[str], NDArray[np.int64]]:
    found = [(n, kg.entity_index.get(kg.aliases.canonical(n))) for n in names]
    kept = [(n, i) for n, i in found if i is not None]
    return [n for n, _ in kept], np.array([i for _, i in kept], dtype=np.int64)


def _relation_mask(kg: KnowledgeGraph, relations: Sequence[str]) -> NDArray[np.bool_]:
    ids = [kg.relation_index[r] for r in relations if r in kg.relation_index]
    return np.isin(kg.rel, ids)


def object_room_prior(
    kg: KnowledgeGraph,
    rooms: Sequence[str] | None = None,
    objects: Sequence[str] | None = None,
    relations: Sequence[str] = LOCATION_RELATIONS,
    alpha: float = 1.0,
) -> ObjectRoomPrior:
    """Object-room prior from location facts (object --AtLocation--> room), weights summed.

    Args:
        kg: The knowledge graph.
        rooms: Room vocabulary; by default the entities that ``IsA room``, else every location tail.
        objects: Object vocabulary; by default every head of a location fact into one of the rooms.
        relations: Relations that place an object in a room.
        alpha: Laplace smoothing (must be ≥ 0).
    """
    if alpha < 0:
        raise ConfigError("alpha", alpha, fix="smoothing must be >= 0")
    mask = _relation_mask(kg, relations)
    if rooms is None:
        rooms = _default_rooms(kg, mask)
    room_names, room_ids = _ids(kg, rooms)
    if not room_names:
        raise ConfigError("rooms", list(rooms), fix="name rooms that occur in the knowledge graph")
    in_room = np.isin(kg.tail, room_ids) & mask
    if objects is None:
        objects = sorted({kg.entities[h] for h in np.unique(kg.head[in_room])})
    obj_names, obj_ids = _ids(kg, objects)
    row = np.full(kg.num_entities, -1, dtype=np.int64)
    row[obj_ids] = np.arange(obj_ids.size)
    col = np.full(kg.num_entities, -1, dtype=np.int64)
    col[room_ids] = np.arange(room_ids.size)
    sel = in_room & (row[kg.head] >= 0)
    counts = np.zeros((len(obj_names), len(room_names)))
    np.add.at(counts, (row[kg.head[sel]], col[kg.tail[sel]]), kg.weight[sel])
    return ObjectRoomPrior(obj_names, room_names, counts, alpha)


def _default_rooms(kg: KnowledgeGraph, location: NDArray[np.bool_]) -> list[str]:
    if "IsA" in kg.relation_index and "room" in kg.entity_index:
        isa = (kg.rel == kg.relation_index["IsA"]) & (kg.tail == kg.entity_index["room"])
        if isa.any():
            return sorted(kg.entities[h] for h in np.unique(kg.head[isa]))
    return sorted(kg.entities[t] for t in np.unique(kg.tail[location]))


@dataclass
class ObjectRelations:
    """Object-object relation counts.

    Attributes:
        objects: Vocabulary.
        relations: Relation names (the middle axis of :attr:`counts`).
        counts: ``(O, K, O)`` summed weights (counts, for Visual Genome) of ``object --relation--> object``.
    """

    objects: list[str]
    relations: list[str]
    counts: F

    def adjacency(self, min_count: float = HSPNAV_MIN_COUNT) -> NDArray[np.bool_]:
        """``(O, O)`` symmetric: some relation's count between the two exceeds ``min_count``."""
        strong: NDArray[np.bool_] = np.asarray((self.counts > min_count).any(axis=1))
        out: NDArray[np.bool_] = np.asarray(strong | strong.T)
        return out

    def cooccurrence(self) -> F:
        """``(O, O)`` symmetric total weight over all relations."""
        total = self.counts.sum(axis=1)
        out: F = total + total.T
        return out

    def to_scipy(self, min_count: float = HSPNAV_MIN_COUNT) -> sp.csr_matrix:
        """The thresholded adjacency as a sparse matrix."""
        return sp.csr_matrix(self.adjacency(min_count).astype(np.float64))


def object_relations(
    kg: KnowledgeGraph, objects: Sequence[str], relations: Sequence[str] | None = None
) -> ObjectRelations:
    """Relation counts between the given objects (all relations by default)."""
    names, ids = _ids(kg, objects)
    rel_names = list(relations) if relations is not None else list(kg.relations)
    rel_col = np.full(len(kg.relations), -1, dtype=np.int64)
    for k, r in enumerate(rel_names):
        if r in kg.relation_index:
            rel_col[kg.relation_index[r]] = k
    pos = np.full(kg.num_entities, -1, dtype=np.int64)
    pos[ids] = np.arange(ids.size)
    sel = (pos[kg.head] >= 0) & (pos[kg.tail] >= 0) & (rel_col[kg.rel] >= 0)
    counts = np.zeros((len(names), len(rel_names), len(names)))
    np.add.at(counts, (pos[kg.head[sel]], rel_col[kg.rel[sel]], pos[kg.tail[sel]]), kg.weight[sel])
    return ObjectRelations(names, rel_names, counts)


@dataclass
class RoomTransitions:
    """The room-to-room matrix A_R.

    Attributes:
        rooms: Room vocabulary.
        counts: ``(R, R)`` adjacency counts (both directions of each observed adjacency).
        alpha: Laplace smoothing.
    """

    rooms: list[str]
    counts: F
    alpha: float

    @property
    def matrix(self) -> F:
        """Row-normalised (counts + α): each row a distribution over next rooms."""
        return laplace_rows(self.counts, self.alpha)


def room_transitions(
    scenes: Iterable[Iterable[tuple[str, str]]], rooms: Sequence[str] | None = None, alpha: float = 1.0
) -> RoomTransitions:
    """Estimate A_R from room adjacencies.

    Args:
        scenes: One iterable of ``(room_a, room_b)`` adjacencies (doors, open passages) per scene; a
            networkx graph over room labels works too (its edges are the pairs).
        rooms: Vocabulary (rooms seen in ``scenes``, sorted, by default); pairs outside it are ignored.
        alpha: Laplace smoothing (must be ≥ 0).
    """
    if alpha < 0:
        raise ConfigError("alpha", alpha, fix="smoothing must be >= 0")
    pairs = [tuple(p) for scene in scenes for p in (scene.edges() if hasattr(scene, "edges") else scene)]
    vocab = list(rooms) if rooms is not None else sorted({r for p in pairs for r in p})
    index = {r: i for i, r in enumerate(vocab)}
    counts = np.zeros((len(vocab), len(vocab)))
    for a, b in pairs:
        if a in index and b in index:
            counts[index[a], index[b]] += 1
            counts[index[b], index[a]] += 1
    return RoomTransitions(vocab, counts, alpha)
