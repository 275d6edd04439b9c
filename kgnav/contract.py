"""The seam between agents and environments: a task description, an episode record, the agent protocol.

Every environment puts a :class:`TaskSpec` in ``info["task"]`` at reset, so it survives any Gymnasium
wrapper; agents (planners and learned policies) read the action layout, vocabularies and step limit from
it and never hold the environment. The final step's ``info["episode"]`` is an :class:`EpisodeRecord`;
:func:`kgnav.metrics.episode_metrics` scores it. Privileged training signals (the teacher's action,
heuristic labels) arrive in ``info["teacher"]`` through the ``teacher`` wrapper, never from the env's tables.

This module is kgnav's base layer: it imports nothing from the rest of the package but its errors.

Examples:
    >>> vocab = Vocabulary(labels=("bed", "sofa"), rooms=("bedroom",))
    >>> task = TaskSpec(kind="house", num_actions=12, stop_action=9, node_actions=9, object_stop=True,
    ...                 success="view", max_steps=40, vocabulary=vocab, instruction="Find the bed.")
    >>> task.stop_naming(1), task.is_stop(9), task.is_stop(3)
    (11, True, False)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import IncompatibleAgent

__all__ = ["Agent", "EpisodeRecord", "Requirements", "SlotAgent", "TaskSpec", "TeacherSignal", "Vocabulary", "require"]

SuccessRule = Literal["view", "radius", "cells"]


@dataclass(frozen=True)
class Vocabulary:
    """The label and room vocabularies of an environment (agents key what they build per vocabulary by it).

    Attributes:
        labels: Object label of each label id (``observation["labels"]`` holds these ids).
        rooms: Room type of each room id (``observation["room"]``), empty where rooms are not labelled.
    """

    labels: tuple[str, ...] = ()
    rooms: tuple[str, ...] = ()


@dataclass(frozen=True)
class TaskSpec:
    """What an agent may know of a task before acting: the action layout, vocabularies, limits, the episode.

    Attributes:
        kind: ``"r2r"``, ``"reverie"``, ``"house"``, ``"asknav"`` or ``"grid"``.
        num_actions: Size of the ``Discrete`` action space.
        stop_action: The action that ends the episode (grid worlds: "stay").
        node_actions: Actions ``a < node_actions`` move to node ``a`` of the graph (0 on grid worlds, whose
            actions are motions); also the size of the node masks of an observation.
        object_stop: Whether ``stop_action + 1 + j`` stops naming the object in label slot ``j``.
        success: ``"view"`` (stop where the target is visible: REVERIE, houses), ``"radius"`` (stop within a
            distance of the goal: R2R, ASKNAV) or ``"cells"`` (grid worlds: within 3 cells after "stay").
        max_steps: Step limit (actions).
        vocabulary: Label and room vocabularies.
        instruction: The episode's instruction (empty on grid worlds, whose goal is an image).
        episode_id: The episode's ``instr_id`` (what predictions are keyed by).
        max_degree: Neighbour slots of an observation (0 on grid worlds).
        max_objects: Label slots of an observation (0 on grid worlds).
        scene: The world the episode runs in (a grid world's name, a scan or house id), for agents whose
            learnt model is tied to one world (successor features encode its dynamics).
        neighbour_actions: The local layout of a graph env (VNLA / AKCR-AH): actions ``a < neighbour_actions``
            move to the neighbour in slot ``a`` of ``observation["neighbours"]``, ``neighbour_actions`` stays,
            ``stop_action`` stops (0 in every other layout).
    """

    kind: str
    num_actions: int
    stop_action: int
    node_actions: int
    object_stop: bool
    success: SuccessRule
    max_steps: int
    vocabulary: Vocabulary = field(default_factory=Vocabulary)
    instruction: str = ""
    episode_id: str = ""
    max_degree: int = 0
    max_objects: int = 0
    scene: str = ""
    neighbour_actions: int = 0

    @property
    def graph(self) -> bool:
        """Whether actions name graph nodes (the observation lists neighbours, visited and frontier nodes)."""
        return self.node_actions > 0

    def is_stop(self, action: int) -> bool:
        """Whether ``action`` ends the episode (plain stop or stop naming an object)."""
        return action == self.stop_action or (self.object_stop and action > self.stop_action)

    def stop_naming(self, slot: int) -> int:
        """The action that stops naming the object in label slot ``slot`` (plain stop without grounding)."""
        return self.stop_action + 1 + slot if self.object_stop else self.stop_action


@dataclass(frozen=True)
class Requirements:
    """What an agent needs of a task; :func:`require` checks them at reset.

    Attributes:
        graph: Node actions and graph observations (neighbours, visited / frontier masks).
        teacher: ``info["teacher"]`` (the ``teacher`` wrapper).
        kinds: Task kinds the agent was built for (empty: any).
    """

    graph: bool = False
    teacher: bool = False
    kinds: tuple[str, ...] = ()


def require(agent: str, needs: Requirements, task: TaskSpec, info: dict[str, Any]) -> None:
    """Raise :class:`~kgnav.errors.IncompatibleAgent` listing what ``agent`` needs and the task lacks."""
    missing = []
    if needs.graph and not task.graph:
        missing.append("graph observations and node actions (r2r, reverie, house, asknav)")
    if needs.teacher and "teacher" not in info:
        missing.append("info['teacher'] (wrap the env with the 'teacher' wrapper: --wrapper teacher)")
    if needs.kinds and task.kind not in needs.kinds:
        missing.append(f"a task of kind {', '.join(needs.kinds)}")
    if missing:
        raise IncompatibleAgent(agent, task.kind, missing)


@dataclass(frozen=True)
class EpisodeRecord:
    """What happened in one episode: the final ``info["episode"]``, scored by :func:`kgnav.metrics.episode_metrics`.

    Attributes:
        kind: The task kind (as :attr:`TaskSpec.kind`).
        instr_id: The episode's id.
        scan: Scene id (scan, house or grid world).
        target: Target class, for reports (never shown to an agent).
        trajectory: Node (or state) ids, one per hop, start included.
        nodes: The same as dense indices.
        hop_lengths: Metres of each hop (graph distance between consecutive nodes; cells on grid worlds).
        goal_distances: Distance from each trajectory node to the nearest goal.
        at_goal: Whether stopping at each trajectory node succeeds (the task's goal rule).
        shortest: Distance from the start to the episode's goal (SPL's ℓ).
        steps: Actions taken.
        stopped: The episode ended by the agent's stop (not the step limit, nor an invalid move).
        finished: Success is granted at the final node (stopped, or at the step limit on graph tasks).
        pred_objid: The object named at stop (REVERIE, houses).
        target_objid: The target object's id.
        final_room: Room of the final node (houses, ASKNAV).
        target_room: The goal room (ASKNAV).
        invalid: Actions that were not possible.
        optimal_steps: A* steps from start to goal (grid worlds; SF-ODNav's path-ratio reference).
        final_error: NE: distance from the final node to the reference path's end, as R2R's and REVERIE's
            evaluation scripts (and ``kgnav eval``) measure it (``None``: ``goal_distances[-1]``). On
            REVERIE the two differ: success is stopping at any viewpoint that sees the object, while NE is
            measured to the one the reference path ends at.
    """

    kind: str
    instr_id: str
    scan: str
    target: str | None
    trajectory: tuple[str, ...]
    nodes: tuple[int, ...]
    hop_lengths: tuple[float, ...]
    goal_distances: tuple[float, ...]
    at_goal: tuple[bool, ...]
    shortest: float
    steps: int
    stopped: bool
    finished: bool
    pred_objid: str | None = None
    target_objid: str | None = None
    final_room: str | None = None
    target_room: str | None = None
    invalid: int = 0
    optimal_steps: int | None = None
    final_error: float | None = None

    def prediction(self) -> dict[str, Any]:
        """The episode's answer in the format ``kgnav eval`` reads."""
        out: dict[str, Any] = {"instr_id": self.instr_id, "trajectory": [[v, 0, 0] for v in self.trajectory]}
        if self.kind in ("reverie", "house"):
            out["pred_objid"] = self.pred_objid
        return out


@dataclass(frozen=True)
class TeacherSignal:
    """Privileged signals for imitation, in ``info["teacher"]`` (added by the ``teacher`` wrapper).

    Attributes:
        action: The teacher's next action (DUET's R2R teacher on graph tasks: the unvisited explored node
            minimising d(here, v) + d(v, goal), or stop at a goal; the next A* action on grid worlds; on
            objectnav the geodesic descent, in the subgoal layout the pixel of the highest ``values``).
        shortest: The next action along the shortest path to the nearest goal (the oracle's).
        stop: The stop action to take here (naming the target where one of this node's slots shows it).
        at_goal: Whether stopping here succeeds.
        goal_distance: ``(max_nodes,)`` distance from each node to the nearest goal (``inf`` past the scene's
            nodes); the source of heuristic labels such as AZHP eq. 14's ā^π. Empty on grid worlds.
        off_path: Distance from here to the closest node of the reference path.
        goal_room: The goal's room type where the task names one (ASKNAV's [R]; a room-classification label).
        values: The oracle's value of every action where the env defines one (objectnav's subgoal layout:
            :func:`~kgnav.envs.objectnav_teacher.subgoal_values`, ``(M · M,)``); the target of a Q-map
            regressed on a teacher. ``None`` elsewhere.
    """

    action: int
    shortest: int
    stop: int
    at_goal: bool
    goal_distance: NDArray[np.float64]
    off_path: float = 0.0
    goal_room: str | None = None
    values: NDArray[np.float32] | None = None


@runtime_checkable
class Agent(Protocol):
    """What ``kgnav run``, the runner and the training loop drive: planners and learned policies alike."""

    def reset(self, task: TaskSpec, observation: Any, info: dict[str, Any], *, seed: int | None = None) -> None:
        """Start an episode."""

    def act(self, observation: Any, info: dict[str, Any]) -> int:
        """The next action."""


@runtime_checkable
class SlotAgent(Protocol):
    """An agent that decides for many episodes at once, each kept in its own slot (batched evaluation).

    What the runner drives with ``RunSpec.lockstep > 1`` (``kgnav run --lockstep B``): ``B`` episodes step
    in lock-step through :class:`kgnav.envs.vector.NavVectorEnv`, one :meth:`act_slots` (one batched
    forward, for a learned agent) per step for all that are running, and a slot whose episode ended starts
    the next. Planners that decide one episode at a time implement only :class:`Agent`.
    """

    def reset_slot(
        self, slot: int, task: TaskSpec, observation: Any, info: dict[str, Any], *, seed: int | None = None
    ) -> None:
        """Start an episode in ``slot`` (the slot's previous episode, if any, is over)."""

    def act_slots(
        self, slots: Sequence[int], observations: Sequence[Any], infos: Sequence[dict[str, Any]]
    ) -> list[int]:
        """The next action of each running slot, in the order of ``slots``."""
