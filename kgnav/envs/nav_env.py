"""The graph navigation environment behind ``r2r``, ``reverie``, ``house`` and ``asknav``.

Actions (one ``Discrete`` space): ``a < max_nodes`` moves to node ``a`` — a navigable neighbour, or any
node of the explored map (visited or frontier; the global action space of DUET / AZHP), reached along
the shortest path through visited nodes with every hop recorded; ``a == max_nodes`` stops;
``a == max_nodes + 1 + j`` stops and names the object in slot ``j`` of ``observation["labels"]``
(REVERIE grounding). An action that is not possible (an unexplored node, the current node, an empty
slot) changes nothing, counts as a step and sets ``info["invalid"]``.

The local layout (``actions="local"``, the action space of VNLA / AKCR-AH's agent, which moves between
adjacent viewpoints): ``a < max_degree`` moves to the neighbour in slot ``a`` of
``observation["neighbours"]``; ``a == max_degree`` stays at the viewpoint (VNLA's camera actions
collapsed into one: the observation is already the panorama, so turning only spends a step);
``a == max_degree + 1`` stops. :meth:`GraphNavEnv.move_action` gives the action that moves to a
neighbour in either layout.

Observation (``spaces.Dict``, padded to the task set's sizes; ``-1`` pads): current node index,
position, heading, navigable neighbours with their positions (as MatterSim's navigable locations) and
relative heading / elevation / distance, the visited and
frontier masks of the explored map, the label ids seen here and from each neighbour (with seeded
detector noise) and how far each is where positions are known (houses; -1 elsewhere), the room id
of the current node and of each neighbour where rooms are labelled (houses; -1 elsewhere), the
instruction (text and encoding), the step count and an action mask.

Every array of an observation is fresh (users keep observations); the rows they are copied from are
built once per scene (per node, and per edge for the geometry seen on arrival along it).
"""

from __future__ import annotations

import copy
from collections import OrderedDict
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from kgnav import metrics as M
from kgnav.contract import EpisodeRecord, TaskSpec, Vocabulary
from kgnav.envs.nav_state import I64, DetectorNoise, NavState, episode_record
from kgnav.errors import ConfigError
from kgnav.graph.algorithms import explored_path
from kgnav.text import TextEncoder, make_encoder

from .rewards import azhp_low_level
from .scene import Scene
from .scene_tables import SceneTables, _readonly, _relative, build_tables
from .tasks import NavTask, TaskSet

DUET_MAX_STEPS = 15
"""DUET / AZHP: at most 15 global actions per episode (DUET's ``max_action_len``)."""
ASKNAV_SUCCESS_RADIUS = 2.0
"""VNLA / ASKNAV ``success_radius`` (m)."""
ACTION_LAYOUTS = ("global", "local")
"""Action layouts of :class:`GraphNavEnv` (see the module docstring)."""
TABLE_CACHE = 32
"""Scenes whose prepared tables are kept (about 1-2 MB each on Matterport3D scans)."""


class GraphNavEnv(gym.Env[dict[str, Any], np.int64]):
    """Navigation on a scene graph; see the module docstring.

    Args:
        tasks: Where episodes come from.
        max_steps: Step limit (actions, not hops); 15 as DUET on real scans.
        encoder: Text encoder (name or instance) for ``instruction_encoding``.
        noise: Detector noise on labels.
        success_radius: Metres within which stopping succeeds (R2R 3.0, ASKNAV 2.0); REVERIE and houses
            succeed at viewpoints that see the target instead.
        render_mode: ``"rgb_array"`` for :meth:`render`.
        actions: ``"global"`` (move to any explored node; DUET / AZHP) or ``"local"`` (a neighbour slot,
            stay or stop; VNLA / AKCR-AH); see the module docstring.
        max_hops: A walking budget beside the step limit (``None``: none): the episode is truncated once
            the agent has walked this many edges, and a global move is cut where the budget runs out. A
            planner of the global layout with ``max_hops = max_steps`` walks what an agent of the local
            layout may walk in ``max_steps`` actions (one per hop, one for the stop), so the two layouts
            can be compared on one budget.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}  # noqa: RUF012

    def __init__(
        self,
        tasks: TaskSet,
        max_steps: int = DUET_MAX_STEPS,
        encoder: TextEncoder | str = "hashing",
        noise: DetectorNoise | None = None,
        success_radius: float | None = None,
        render_mode: str | None = None,
        actions: str = "global",
        max_hops: int | None = None,
    ) -> None:
        if actions not in ACTION_LAYOUTS:
            raise ConfigError("actions", actions, fix=f"one of {', '.join(ACTION_LAYOUTS)}")
        if max_steps < 1:
            raise ConfigError("max_steps", max_steps, fix="allow at least one step")
        if max_hops is not None and max_hops < 1:
            raise ConfigError("max_hops", max_hops, fix="allow at least one hop, or None for no walking budget")
        self.tasks, self.max_steps, self.render_mode = tasks, max_steps, render_mode
        self.max_hops = max_hops
        self.encoder = make_encoder(encoder) if isinstance(encoder, str) else encoder
        self.noise = noise or DetectorNoise()
        default_radius = ASKNAV_SUCCESS_RADIUS if tasks.kind == "asknav" else M.SUCCESS_DISTANCE
        self.success_radius = default_radius if success_radius is None else success_radius
        self.by_object = tasks.success_rule == "view"
        n, d, o = tasks.max_nodes, tasks.max_degree, tasks.max_objects
        self.label_index = {lab: k for k, lab in enumerate(tasks.labels)}
        v = max(1, len(tasks.labels))
        self.room_index = {r: k for k, r in enumerate(tasks.rooms)}
        nr = max(1, len(tasks.rooms))
        self.local = actions == "local"
        self.goal_stop = n  # the stop of the global layout (every layout is executed in it)
        self.stay_action = d if self.local else -1
        self.stop_action = d + 1 if self.local else n
        num_actions = d + 2 if self.local else n + 1 + o
        self.action_space = spaces.Discrete(num_actions)
        self.vocabulary = Vocabulary(tuple(tasks.labels), tuple(tasks.rooms))
        inf = np.float32(np.inf)
        self.observation_space = spaces.Dict(
            {
                "node": spaces.Discrete(n),
                "position": spaces.Box(-inf, inf, (3,), np.float32),
                "heading": spaces.Box(-np.pi, np.pi, (1,), np.float32),
                "neighbours": spaces.Box(-1, n - 1, (d,), np.int64),
                "neighbour_positions": spaces.Box(-inf, inf, (d, 3), np.float32),
                "neighbour_geometry": spaces.Box(-inf, inf, (d, 3), np.float32),
                "visited": spaces.MultiBinary(n),
                "frontier": spaces.MultiBinary(n),
                "labels": spaces.Box(-1, v - 1, (o,), np.int64),
                "neighbour_labels": spaces.Box(-1, v - 1, (d, o), np.int64),
                "label_distances": spaces.Box(-1.0, inf, (o,), np.float32),
                "neighbour_label_distances": spaces.Box(-1.0, inf, (d, o), np.float32),
                "room": spaces.Box(-1, nr - 1, (1,), np.int64),
                "neighbour_rooms": spaces.Box(-1, nr - 1, (d,), np.int64),
                "instruction": spaces.Text(tasks.max_instruction, min_length=0, charset=tasks.charset),
                "instruction_encoding": spaces.Box(-1.0, 1.0, (self.encoder.dim,), np.float32),
                "step": spaces.Discrete(max_steps + 1),
                "action_mask": spaces.MultiBinary(num_actions),
            }
        )
        self._tables: OrderedDict[str, SceneTables] = OrderedDict()  # least recently used first
        self.table_cache = TABLE_CACHE
        self._current: SceneTables  # the running episode's scene tables (set by reset)
        self.state: NavState | None = None
        self._encoding = np.zeros(self.encoder.dim, np.float32)
        self._text = ""
        self._moved = 0.0

    # ------------------------------------------------------------------ episode
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode: ``options={"episode": i}`` picks one, otherwise the seeded RNG does."""
        super().reset(seed=seed)
        index = (options or {}).get("episode")
        if index is None:
            index = int(self.np_random.integers(len(self.tasks)))
        scene, task = self.tasks.get(int(index))
        tables = self._scene_tables(scene)
        g = scene.graph
        goals = np.array(sorted(g.index_of[v] for v in task.episode.goal_viewpoints if v in g.index_of), np.int64)
        n = self.tasks.max_nodes
        start = g.index_of[task.episode.start]
        goal_distance = g.distances[:, goals].min(axis=1)
        goal_mask = self.tasks.goal_mask(goal_distance, goals, self.success_radius)
        labels = self._noisy_labels(tables)
        explored = np.zeros(n + 1 + self.tasks.max_objects, np.int8)
        explored[self.goal_stop] = 1
        heading = float(task.episode.heading)
        self.state = s = NavState(
            scene=scene,
            task=task,
            goals=goals,
            goal_distance=goal_distance,
            goal_mask=goal_mask,
            node=start,
            heading=heading,
            visited=np.zeros(n, np.int8),
            frontier=np.zeros(n, np.int8),
            labels=labels,
            named=tables.named if labels is tables.labels else (labels >= 0).astype(np.int8),
            explored=explored,
            view=_relative(tables.direction[start], tables.degree[start], heading),
            at_goal=goal_mask.tolist(),
            distance=goal_distance.tolist(),
        )
        self._current = tables
        self._text = task.episode.instruction[: self.tasks.max_instruction]
        charset = set(self.tasks.charset)
        self._text = "".join(c if c in charset else " " for c in self._text)
        self._encoding = np.clip(self.encoder.encode([task.episode.instruction])[0], -1.0, 1.0)
        s.trajectory.append(start)
        s.history.append(start)
        self._visit(start, tables)
        info = self._info(invalid=False, previous=s.distance[start])
        info["task"] = self.task_spec(task)
        return self._observation(tables), info

    def replica(self) -> GraphNavEnv:
        """Another environment over the same task set, sharing its per-scene tables (for lock-step copies)."""
        twin = copy.copy(self)
        twin.state, twin._np_random, twin._np_random_seed = None, None, None
        return twin

    def prepare_replicas(self, count: int) -> None:
        """Keep enough scenes and scene tables for ``count`` lock-step copies running different scenes.

        Four batches' worth: a batch in random episode order touches about ``count`` scenes, and the next
        batches come back to most of them.
        """
        self.table_cache = max(self.table_cache, 4 * count)
        if hasattr(self.tasks, "cache_size"):
            self.tasks.cache_size = max(self.tasks.cache_size, 4 * count)

    @property
    def num_episodes(self) -> int:
        """How many episodes ``reset(options={"episode": i})`` can pick from."""
        return len(self.tasks)

    def task_spec(self, task: NavTask) -> TaskSpec:
        """The :class:`~kgnav.contract.TaskSpec` of an episode (what agents read from ``info["task"]``)."""
        return TaskSpec(
            kind=self.tasks.kind,
            num_actions=int(self.action_space.n),  # type: ignore[attr-defined]
            stop_action=self.stop_action,
            node_actions=0 if self.local else self.stop_action,
            object_stop=self.tasks.max_objects > 0 and not self.local,
            neighbour_actions=self.tasks.max_degree if self.local else 0,
            success="view" if self.by_object else "radius",
            max_steps=self.max_steps,
            vocabulary=self.vocabulary,
            instruction=task.episode.instruction,
            episode_id=task.episode.instr_id,
            max_degree=self.tasks.max_degree,
            max_objects=self.tasks.max_objects,
            scene=task.episode.scan,
        )

    def step(self, action: np.int64 | int) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Take one action; see the module docstring."""
        s = self.state
        if s is None or s.done:
            raise ConfigError("step", "called before reset or after the episode ended", fix="call reset() first")
        tables = self._current
        a = int(action)
        previous_node, previous = s.node, s.distance[s.node]
        invalid, stopped = False, False
        self._moved = 0.0
        if self.local:  # executed in the global layout: a neighbour's node, or stop
            if not 0 <= a < self.stop_action + 1:
                invalid, a = True, self.stay_action
            if a == self.stay_action:
                a = -1
            elif a == self.stop_action:
                a = self.goal_stop
            else:
                a = int(tables.neighbours[s.node, a])
                invalid = a < 0
        if a < 0:
            invalid = invalid or not self.local  # the local layout's stay is a move in place; a negative node is not
        elif a < self.goal_stop:
            invalid = not self._move(a, tables)
        else:
            stopped = True
            if a > self.goal_stop:
                slot = a - self.goal_stop - 1
                obj = int(tables.slots[s.node, slot]) if slot < tables.slots.shape[1] else -1
                if obj < 0 or s.labels[s.node, slot] < 0:
                    invalid = True
                else:
                    s.pred_objid = s.scene.objects[obj].obj_id
        s.steps += 1
        s.invalid += invalid
        s.history.append(s.node)
        walked_out = self.max_hops is not None and len(s.trajectory) - 1 >= self.max_hops
        truncated = not stopped and (s.steps >= self.max_steps or walked_out)
        s.done = stopped or truncated
        info = self._info(invalid, previous, stopped=stopped, left=previous_node)
        info["moved"] = self._moved
        reward = azhp_low_level(previous, info["distance"], stopped, info["success"], info["passed_goal"])
        return self._observation(tables), reward, stopped, truncated, info

    # ------------------------------------------------------------------ moves
    def _move(self, target: int, tables: SceneTables) -> bool:
        s = self.state
        assert s is not None
        if target == s.node or target not in s.known:
            return False
        path = [target] if target in tables.nbr_sets[s.node] else self.explored_path(s.node, target)
        if not path:
            return False
        if self.max_hops is not None:  # the walking budget cuts the move short
            path = path[: max(0, self.max_hops - (len(s.trajectory) - 1))]
            if not path:
                return False
        edge = -1
        for hop in path:
            edge = tables.hop_edge[s.node][hop]
            s.heading = tables.edge_heading[edge]
            self._moved += tables.edge_length[edge]
            s.node = hop
            s.trajectory.append(hop)
            self._visit(hop, tables)
        s.view = tables.edge_view[edge]
        return True

    def explored_path(self, source: int, target: int) -> list[int]:
        """Shortest path (excluding ``source``) to an explored node, through visited nodes only."""
        s = self.state
        assert s is not None
        return explored_path(self._current.adjacency, s.visited, source, target)

    def _visit(self, node: int, tables: SceneTables) -> None:
        s = self.state
        assert s is not None
        if s.visited[node]:
            return
        s.visited[node] = 1
        s.frontier[node] = 0
        s.explored[node] = 1
        s.known.add(node)
        known, frontier, explored = s.known, s.frontier, s.explored
        for v in tables.nbr_lists[node]:  # neighbours not seen before join the frontier
            if v not in known:
                known.add(v)
                frontier[v] = 1
                explored[v] = 1

    # ------------------------------------------------------------------ observation and info
    def _observation(self, tables: SceneTables) -> dict[str, Any]:
        s = self.state
        assert s is not None
        node = s.node
        static = tables.static[node]
        if static is None:  # built on the first visit (what is seen from the neighbours is (D, L) per node)
            pad = tables.neighbours_pad[node]
            static = tables.static[node] = _readonly(
                tables.pos[node],
                tables.neighbours[node],
                tables.neighbour_pos[node],
                tables.labels[node],
                tables.labels[pad],
                tables.label_dist[node],
                tables.label_dist[pad],
                tables.rooms[node : node + 1],
                tables.rooms[pad],
            )
        position, neighbours, neighbour_pos, labels, seen_there, label_dist, seen_dist, room, rooms = static
        if s.labels is not tables.labels:  # this episode's detector noise
            labels, seen_there = s.labels[node], s.labels[tables.neighbours_pad[node]]
        geometry, heading = s.view
        # every array is a copy: users keep observations, and no two may share memory (Gymnasium's check)
        return {
            "node": node,
            "position": position.copy(),
            "heading": heading.copy(),
            "neighbours": neighbours.copy(),
            "neighbour_positions": neighbour_pos.copy(),
            "neighbour_geometry": geometry.copy(),
            "visited": s.visited.copy(),
            "frontier": s.frontier.copy(),
            "labels": labels.copy(),
            "neighbour_labels": seen_there.copy(),
            "label_distances": label_dist.copy(),
            "neighbour_label_distances": seen_dist.copy(),
            "room": room.copy(),
            "neighbour_rooms": rooms.copy(),
            "instruction": self._text,
            "instruction_encoding": self._encoding.copy(),
            "step": s.steps,
            "action_mask": self.action_mask(),
        }

    def action_mask(self) -> NDArray[np.int8]:
        """1 for each action that is possible now (a fresh array)."""
        s = self.state
        assert s is not None
        node = s.node
        if self.local:
            mask = np.ones(self.stop_action + 1, np.int8)
            mask[: self.stay_action] = self._current.neighbours[node] >= 0
            return mask
        mask = s.explored.copy()
        mask[node] = 0
        mask[self.goal_stop + 1 :] = s.named[node]
        return mask

    def move_action(self, node: int) -> int:
        """The action that moves to ``node``: the node itself (global layout) or its neighbour slot (local)."""
        if not self.local:
            return node
        s = self.state
        assert s is not None
        slots = np.flatnonzero(self._current.neighbours[s.node] == node)
        if slots.size == 0:
            raise ConfigError("node", node, fix=f"the local layout moves to a neighbour of node {s.node} only")
        return int(slots[0])

    def is_stop(self, action: int) -> bool:
        """Whether ``action`` ends the episode (stop, or stop naming an object)."""
        return action == self.stop_action or (not self.local and action > self.stop_action)

    def at_goal(self, node: int) -> bool:
        """Whether stopping at ``node`` succeeds."""
        s = self.state
        assert s is not None
        return s.at_goal[node]

    def _info(self, invalid: bool, previous: float, stopped: bool = False, left: int | None = None) -> dict[str, Any]:
        s = self.state
        assert s is not None
        node, scene = s.node, s.scene
        info: dict[str, Any] = {
            "viewpoint": scene.graph.ids[node],
            "distance": s.distance[node],
            "previous_distance": previous,
            "invalid": invalid,
            "success": self.at_goal(node),
            "stopped": stopped,
            "hops": len(s.trajectory) - 1,
            "passed_goal": left is not None and not stopped and node != left and self.at_goal(left),
            "room": scene.node_rooms[node] if scene.node_rooms else None,
        }
        if s.done:
            info["episode"] = self.record(stopped)
        return info

    def record(self, stopped: bool = False) -> EpisodeRecord:
        """The running episode as an :class:`~kgnav.contract.EpisodeRecord` (``info["episode"]`` at its end)."""
        assert self.state is not None
        return episode_record(self.state, stopped)

    # ------------------------------------------------------------------ tables
    def _scene_tables(self, scene: Scene) -> SceneTables:
        tables = self._tables.get(scene.scan)
        if tables is None:
            tables = self._tables[scene.scan] = self._build_tables(scene)
            if len(self._tables) > self.table_cache:
                self._tables.popitem(last=False)
        self._tables.move_to_end(scene.scan)
        return tables

    def _build_tables(self, scene: Scene) -> SceneTables:
        return build_tables(scene, self.tasks.max_degree, self.tasks.max_objects, self.label_index, self.room_index)

    def _noisy_labels(self, tables: SceneTables) -> I64:
        labels = tables.labels
        if self.noise.miss_rate == 0 and self.noise.confusion_rate == 0:
            return labels
        rng = np.random.default_rng(self.np_random.integers(2**63))
        noisy = labels.copy()
        real = noisy >= 0
        noisy[real & (rng.random(noisy.shape) < self.noise.miss_rate)] = -1
        confuse = (noisy >= 0) & (rng.random(noisy.shape) < self.noise.confusion_rate)
        noisy[confuse] = rng.integers(0, max(1, len(self.tasks.labels)), int(confuse.sum()))
        return _readonly(noisy)[0]

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """A top-down picture of the scene and the trajectory so far (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array" or self.state is None:
            return None
        from .render import scene_image

        s = self.state
        return scene_image(s.scene, s.trajectory, goals=s.goals.tolist())
