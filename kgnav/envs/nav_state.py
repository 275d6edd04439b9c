"""A running graph-navigation episode's state (what the teacher, the assistant and wrappers read) and its record."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from kgnav.contract import EpisodeRecord
from kgnav.envs.scene import Scene
from kgnav.envs.tasks import NavTask
from kgnav.errors import ConfigError

__all__ = ["I64", "DetectorNoise", "NavState", "episode_record"]


I64 = NDArray[np.int64]


@dataclass(frozen=True)
class DetectorNoise:
    """Seeded noise on the labels an agent sees.

    Attributes:
        miss_rate: Probability that a visible object is not reported.
        confusion_rate: Probability that a reported object's label is replaced by a random label.
    """

    miss_rate: float = 0.0
    confusion_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("miss_rate", "confusion_rate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(name, getattr(self, name), fix="a probability in [0, 1]")


@dataclass
class NavState:
    """Everything about the running episode (what the teacher, the assistant and wrappers read)."""

    scene: Scene
    task: NavTask
    goals: I64
    goal_distance: NDArray[np.float64]  # (N,) shortest-path distance to the nearest goal
    goal_mask: NDArray[np.bool_]  # (N,) where stopping succeeds
    node: int
    heading: float
    visited: NDArray[np.int8]
    frontier: NDArray[np.int8]
    labels: I64  # (N + 1, L) label table of this episode (detector noise applied; read-only)
    named: NDArray[np.int8]  # (N + 1, L) 1 where a label slot shows an object
    explored: NDArray[np.int8]  # action mask of the explored map: visited | frontier, and stop
    view: tuple[NDArray[np.float32], NDArray[np.float32]]  # the observed neighbour geometry and heading
    at_goal: list[bool]  # goal_mask as a list (read every step)
    distance: list[float]  # goal_distance as a list
    trajectory: list[int] = field(default_factory=list)
    history: list[int] = field(default_factory=list)  # the node after each step (reset included)
    known: set[int] = field(default_factory=set)  # the visited and frontier nodes
    steps: int = 0
    pred_objid: str | None = None
    invalid: int = 0  # actions that were not possible
    done: bool = False


def episode_record(s: NavState, stopped: bool = False) -> EpisodeRecord:
    """The episode of state ``s`` as an :class:`~kgnav.contract.EpisodeRecord` (``info["episode"]`` at its end)."""
    ep, g, scene = s.task.episode, s.scene.graph, s.scene
    traj = np.asarray(s.trajectory)
    final = s.trajectory[-1]
    return EpisodeRecord(
        kind=s.task.kind,
        instr_id=ep.instr_id,
        scan=ep.scan,
        target=s.task.target,
        trajectory=tuple(g.ids[v] for v in s.trajectory),
        nodes=tuple(s.trajectory),
        hop_lengths=tuple(g.distances[traj[:-1], traj[1:]].tolist()),
        goal_distances=tuple(s.goal_distance[traj].tolist()),
        at_goal=tuple(s.goal_mask[traj].tolist()),
        shortest=float(g.distances[traj[0], g.index_of[ep.goal]]),
        steps=s.steps,
        stopped=stopped,
        finished=s.done,
        pred_objid=s.pred_objid,
        target_objid=ep.obj_id,
        final_room=scene.node_rooms[final] if scene.node_rooms else None,
        target_room=s.task.room,
        invalid=s.invalid,
        final_error=float(g.distances[final, g.index_of[ep.goal]]),
    )
