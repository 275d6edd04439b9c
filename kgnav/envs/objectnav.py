"""``objectnav``: HSPNav's visual semantic navigation on procedural houses with geometry, a continuous pose.

An episode asks for one of the paper's 7 goal categories (bed, counter, shower, sink, sofa, table,
toilet; :data:`GOAL_CLASSES` maps each onto the house classes that count) in a house drawn by the house
generator and rasterised at 0.05 m (:mod:`kgnav.envs.house_raster`). The robot starts on a random free
cell, facing a random way, from which the goal region is reachable and not yet reached.

The ``teacher`` wrapper gives :mod:`~kgnav.envs.objectnav_teacher`'s geodesic teacher (in the discrete
layout it succeeds in 91 of the first 100 episodes of seed 0, stalling in a corner of the free space in the
rest) and, in the subgoal layout, the oracle's value of every sub-goal.

Actions (``actions="discrete"``, ``Discrete(4)``, Habitat's, for baselines): 0 stop, 1 forward 0.25 m,
2 turn left 30°, 3 turn right 30°. A forward move stops at the last free point of its segment (real
collisions: the robot's 0.18 m radius). ``actions="subgoal"`` (HSPNav's, ``Discrete(M²)``): a cell
``row · M + col`` of the M × M egocentric local map (:meth:`SemanticMap.crop`'s frame: row 0 ahead, the
robot at the centre), which :meth:`ObjectNavEnv.subgoal` turns into a world sub-goal by HSPNav eqs. 5-6 —
the robot turns to face it and moves ``r = 0.25 m`` towards it; the centre cell (the robot's own) is stop.
Observation: ``depth (H, W, 1)`` metres (``inf`` beyond range), ``semantic (H, W)``
label ids (0 floor, 1 wall, 2 + k a class of ``info["task"].vocabulary.labels``), a flat-shaded ``rgb``,
``semantic_top3`` / ``semantic_conf`` what a segmenter reports (:mod:`kgnav.envs.segmentation`;
``noise=None``: the true label at confidence 1, HSPNav's "+GT"), ``pose (x, y, θ)``, the ``goal``
category and the step; :class:`~kgnav.graph.semantic_map.Camera`'s
defaults (HFOV 90°, 1.25 m, 0.5-5 m, 160 × 120).

Success (HSPNav Sec. III-A): stop within 1.0 m of an instance of the category (footprint distance) with
one in view: shown by a pixel, or — where the instance is too close or too low for the camera's vertical
field of view and 0.5 m minimum range, as a bed beside the robot is — within the horizontal field of view
with no wall between (our reading of "visible"). Reward: HSPNav eq. 2 (−0.01 a step, −0.25 for a move
shorter than 0.125 m, the decrease of the geodesic distance to the goal region, +10 on success). SPL
uses the geodesic from the start. At most 500 steps (Sec. IV-A). Houses without an instance of a category
never get its episodes; the count of draws that found none is ``ObjectNavTasks.skipped``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from kgnav.contract import EpisodeRecord, TaskSpec, Vocabulary
from kgnav.envs.objectnav_tasks import ObjectNavEpisode, ObjectNavTasks, goal_mix
from kgnav.errors import ConfigError, NodeNotFound
from kgnav.goals import GOAL_CLASSES, GOALS, PAPER_GOAL_COUNTS
from kgnav.graph.semantic_map import LOCAL_MAP, Camera, subgoal_point

from .camera import Raycaster
from .house_raster import HouseRaster
from .rewards import HSPNavRewardConfig, hspnav_reward
from .segmentation import SegmentationNoise, segment

__all__ = [
    "GOALS",
    "GOAL_CLASSES",
    "OBJECTNAV_MAX_STEPS",
    "PAPER_GOAL_COUNTS",
    "ObjectNavEnv",
    "ObjectNavTasks",
    "goal_mix",
]

OBJECTNAV_MAX_STEPS = 500
"""HSPNav Sec. III-A: "the agent is allowed to explore up to 500 steps"."""
FORWARD = 0.25
"""Forward step (m)."""
TURN = math.radians(30.0)
"""Turn (rad)."""
STOP, MOVE, LEFT, RIGHT = 0, 1, 2, 3
SUBGOAL_STEP = 0.25
"""HSPNav eq. 6: "r = 0.25 m is the navigation step size" towards a sub-goal."""


def _palette(n: int) -> NDArray[np.uint8]:
    rng = np.random.default_rng(7)
    colours = rng.integers(40, 230, (n, 3)).astype(np.uint8)
    colours[0], colours[1] = (150, 140, 120), (200, 200, 200)  # floor, wall
    return colours


class ObjectNavEnv(gym.Env[dict[str, Any], np.int64]):
    """HSPNav's ObjectNav on procedural houses; see the module docstring.

    Args:
        tasks: Where episodes come from.
        max_steps: Step limit (500).
        camera: The camera (HSPNav's at 160 × 120).
        reward: Eq. 2's constants.
        actions: ``"discrete"`` (stop, forward, left, right) or ``"subgoal"`` (a cell of the local map).
        local_map: M, the local map's side in cells (HSPNav's 128) for ``"subgoal"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        tasks: ObjectNavTasks,
        max_steps: int = OBJECTNAV_MAX_STEPS,
        camera: Camera | None = None,
        reward: HSPNavRewardConfig | None = None,
        render_mode: str | None = None,
        noise: SegmentationNoise | None = None,
        actions: str = "discrete",
        local_map: int = LOCAL_MAP,
    ) -> None:
        if max_steps < 1:
            raise ConfigError("max_steps", max_steps, fix="allow at least one step")
        if actions not in ("discrete", "subgoal"):
            raise ConfigError("actions", actions, fix="'discrete' (stop, forward, left, right) or 'subgoal'")
        if local_map < 3 or local_map % 2:
            raise ConfigError("local_map", local_map, fix="an even side of at least 4 cells (HSPNav's 128)")
        self.actions, self.local_map = actions, local_map
        self.tasks, self.max_steps, self.render_mode, self.noise = tasks, max_steps, render_mode, noise
        self.camera = camera or Camera()
        self.reward_cfg = reward or HSPNavRewardConfig()
        self.cast = Raycaster(self.camera)
        h, w = self.camera.height, self.camera.width
        labels = 2 + len(tasks.classes)
        self.palette = _palette(labels)
        self.vocabulary = Vocabulary(("floor", "wall", *tasks.classes), ())
        self.num_actions = 4 if actions == "discrete" else local_map * local_map
        self.action_space = spaces.Discrete(self.num_actions)
        self.stop_action = STOP if actions == "discrete" else (local_map // 2) * local_map + local_map // 2
        inf = np.float32(np.inf)
        self.observation_space = spaces.Dict(
            {
                "depth": spaces.Box(0.0, inf, (h, w, 1), np.float32),
                "semantic": spaces.Box(-1, labels - 1, (h, w), np.int16),
                "semantic_top3": spaces.Box(-1, labels - 1, (h, w, 3), np.int16),
                "semantic_conf": spaces.Box(0.0, 1.0, (h, w, 3), np.float32),
                "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "pose": spaces.Box(-inf, inf, (3,), np.float32),
                "goal": spaces.Discrete(len(GOALS)),
                "step": spaces.Discrete(max_steps + 1),
            }
        )
        self.episode: ObjectNavEpisode | None = None
        self.raster: HouseRaster | None = None
        self.last_semantic = np.full((h, w), -1, np.int16)

    def replica(self) -> ObjectNavEnv:
        """Another environment over the same houses and camera (for lock-step copies, ``kgnav run --lockstep``)."""
        twin = copy.copy(self)
        twin.episode, twin.raster, twin._np_random, twin._np_random_seed = None, None, None, None
        twin.last_semantic = self.last_semantic.copy()
        return twin

    # ------------------------------------------------------------------ episode
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode: ``options={"episode": i}`` (or one the seeded RNG picks).

        ``"goal"`` (a category of :data:`GOALS`) and ``"pose"`` ``(x, y, θ)`` in ``options`` replace the
        episode's.

        Raises:
            NodeNotFound: An unknown goal category (the valid ones listed) or one this house lacks.
            ConfigError: A pose outside the free space.
        """
        super().reset(seed=seed)
        options = options or {}
        index = options.get("episode")
        if index is None:
            index = int(self.np_random.integers(len(self.tasks)))
        self.index = int(index)
        self.scene, self.raster, self.episode = self.tasks.get(self.index)
        if "goal" in options:
            self.episode = self._with_goal(str(options["goal"]))
        self.pose = self.episode.start
        if "pose" in options:
            x, y, theta = (float(v) for v in options["pose"])
            if not self._free(x, y):
                raise ConfigError("pose", (x, y), fix="a start in the house's free space (env.raster.free)")
            self.pose = (x, y, theta)
            self.episode.shortest = self._distance()
        self.steps, self.length, self.done = 0, 0.0, False
        self.distances = [self._distance()]
        self.positions = [self.pose]
        obs = self._observation()
        info = {"distance": self.distances[-1], "success": False, "task": self._spec()}
        return obs, info

    def _with_goal(self, name: str) -> ObjectNavEpisode:
        assert self.raster is not None and self.episode is not None
        if name not in GOALS:
            raise NodeNotFound(name, where="objectnav's goal categories", fix=f"one of {', '.join(GOALS)}")
        g = GOALS.index(name)
        target = self.tasks._target(self.raster, g)
        if not target.any():
            raise NodeNotFound(name, where=f"house {self.episode.house}", fix="pick a category this house holds")
        field = self.tasks.field(self.episode.house, g)
        ep = ObjectNavEpisode(self.episode.house, g, self.episode.start, field, target, 0.0)
        self.episode, self.pose = ep, ep.start
        ep.shortest = self._distance()
        return ep

    def _spec(self) -> TaskSpec:
        ep = self.episode
        assert ep is not None
        return TaskSpec(
            kind="objectnav",
            num_actions=self.num_actions,
            stop_action=self.stop_action,
            node_actions=0,
            object_stop=False,
            success="radius",
            max_steps=self.max_steps,
            vocabulary=self.vocabulary,
            instruction=f"Find a {GOALS[ep.goal]}.",
            episode_id=f"{self.scene.scan}-{self.index}",
            scene=self.scene.scan,
        )

    def _cell(self, x: float, y: float) -> tuple[int, int] | None:
        assert self.raster is not None
        r = self.raster.raster
        row, col = int((y - r.origin[1]) // r.resolution), int((x - r.origin[0]) // r.resolution)
        if 0 <= row < r.height.shape[0] and 0 <= col < r.height.shape[1]:
            return row, col
        return None

    def _distance(self) -> float:
        assert self.episode is not None
        cell = self._cell(self.pose[0], self.pose[1])
        return float(self.episode.field[cell]) if cell is not None else math.inf

    def _free(self, x: float, y: float) -> bool:
        assert self.raster is not None
        cell = self._cell(x, y)
        return cell is not None and bool(self.raster.free[cell])

    def step(self, action: np.int64 | int) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Act; see the module docstring."""
        if self.episode is None or self.done:
            raise ConfigError("step", "called before reset or after the episode ended", fix="call reset() first")
        a = int(action)
        if not 0 <= a < self.num_actions:
            fix = (
                "0 stop, 1 forward, 2 left, 3 right"
                if self.actions == "discrete"
                else (f"a local-map cell row * {self.local_map} + col in [0, {self.local_map**2})")
            )
            raise ConfigError("action", a, fix=fix)
        x, y, theta = self.pose
        moved = 0.0
        previous = self.distances[-1]
        stopped = a == self.stop_action
        if self.actions == "subgoal" and not stopped:
            gx, gy = self.subgoal(a)
            theta = math.atan2(gy - y, gx - x)
            moved = self.advance(x, y, theta, SUBGOAL_STEP)
            x, y = x + math.cos(theta) * moved, y + math.sin(theta) * moved
        elif a == MOVE:
            moved = self.advance(x, y, theta)
            x, y = x + math.cos(theta) * moved, y + math.sin(theta) * moved
        elif a in (LEFT, RIGHT):
            theta = (theta + (TURN if a == LEFT else -TURN) + math.pi) % (2 * math.pi) - math.pi
        self.pose = (x, y, theta)
        self.steps += 1
        self.length += moved
        distance = self._distance()
        self.distances.append(distance)
        self.positions.append(self.pose)
        obs = self._observation()
        success = stopped and self._succeeds(obs)
        truncated = not stopped and self.steps >= self.max_steps
        self.done = stopped or truncated
        move = a == MOVE if self.actions == "discrete" else not stopped
        reward = hspnav_reward(moved, previous, distance, stopped, self.reward_cfg, move=move, succeeded=success)
        info: dict[str, Any] = {"distance": distance, "success": success, "moved": moved, "stopped": stopped}
        if self.done:
            info["episode"] = self._record(stopped, success)
        return obs, reward, stopped, truncated, info

    def advance(self, x: float, y: float, theta: float, length: float = FORWARD) -> float:
        """How far a move of ``length`` from ``(x, y)`` along ``theta`` gets: to the last free point of its segment."""
        res = self.raster.raster.resolution if self.raster is not None else 0.05
        steps = max(1, math.ceil(length / (res / 2)))
        moved = 0.0
        for k in range(1, steps + 1):
            if not self._free(x + math.cos(theta) * length * k / steps, y + math.sin(theta) * length * k / steps):
                break
            moved = length * k / steps
        return moved

    def subgoal(self, action: int, step: float = SUBGOAL_STEP) -> tuple[float, float]:
        """The world sub-goal of local-map cell ``action`` (``row · M + col``): HSPNav eqs. 5-6.

        :func:`~kgnav.graph.semantic_map.subgoal_point` (atan2 for the printed arctan of absolute values).
        """
        row, col = divmod(int(action), self.local_map)
        x, y, _ = subgoal_point(self.pose, row, col, self.local_map, step)
        return x, y

    def _succeeds(self, obs: dict[str, Any]) -> bool:
        """Within 1.0 m of an instance (in the goal region) with one in view (:meth:`in_view`)."""
        return self._distance() == 0.0 and self.in_view(obs)

    def in_view(self, obs: dict[str, Any]) -> bool:
        """Whether an instance of the goal is in view.

        Some pixel shows it, or (too close or too low for the camera's vertical field of view and range) its
        nearest cell lies within the horizontal field of view with no wall on the way.
        """
        assert self.episode is not None and self.raster is not None
        ids = [
            2 + self.raster.classes.index(c) for c in GOAL_CLASSES[GOALS[self.episode.goal]] if c in self.raster.classes
        ]
        if np.isin(obs["semantic"], ids).any():
            return True
        r = self.raster.raster
        x, y, theta = self.pose
        cells = np.argwhere(self.episode.target)
        centres = np.stack(
            [r.origin[0] + (cells[:, 1] + 0.5) * r.resolution, r.origin[1] + (cells[:, 0] + 0.5) * r.resolution], axis=1
        )
        k = int(np.argmin(np.hypot(centres[:, 0] - x, centres[:, 1] - y)))
        tx, ty = centres[k]
        off = (math.atan2(ty - y, tx - x) - theta + math.pi) % (2 * math.pi) - math.pi
        if abs(off) > math.radians(self.camera.hfov) / 2:
            return False
        n = max(2, int(math.hypot(tx - x, ty - y) / (r.resolution / 2)))
        for t in np.linspace(0.0, 1.0, n)[1:-1]:
            cell = self._cell(x + (tx - x) * t, y + (ty - y) * t)
            if cell is not None and r.label[cell] == 1:
                return False
        return True

    def _record(self, stopped: bool, success: bool) -> EpisodeRecord:
        ep = self.episode
        assert ep is not None
        n = len(self.positions)
        hops = tuple(
            math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(self.positions, self.positions[1:], strict=False)
        )
        at_goal = tuple([d == 0.0 for d in self.distances[:-1]] + [success])
        return EpisodeRecord(
            kind="objectnav",
            instr_id=f"{self.scene.scan}-{self.index}",
            scan=self.scene.scan,
            target=GOALS[ep.goal],
            trajectory=tuple(str(k) for k in range(n)),
            nodes=tuple(range(n)),
            hop_lengths=hops,
            goal_distances=tuple(self.distances),
            at_goal=at_goal,
            shortest=ep.shortest,
            steps=self.steps,
            stopped=stopped,
            finished=True,
        )

    def _observation(self) -> dict[str, Any]:
        assert self.raster is not None and self.episode is not None
        depth, semantic = self.cast(self.raster.raster, self.pose)
        self.last_semantic = semantic.copy()  # what the teacher checks "in view" against (users keep theirs)
        shade = np.clip(1.0 - np.where(np.isfinite(depth), depth, self.camera.range_max) / 8.0, 0.3, 1.0)
        rgb = (self.palette[np.clip(semantic, 0, None)] * shade[..., None]).astype(np.uint8)
        rgb[semantic < 0] = 0
        seed = int(self.tasks.seed * 1_000_003 + self.index)
        top3, conf = segment(semantic, len(self.vocabulary.labels), self.noise, seed, self.steps)
        return {
            "depth": depth[..., None],
            "semantic": semantic,
            "semantic_top3": top3,
            "semantic_conf": conf,
            "rgb": rgb,
            "pose": np.asarray(self.pose, np.float32),
            "goal": self.episode.goal,
            "step": self.steps,
        }

    @property
    def num_episodes(self) -> int:
        """How many episodes ``reset(options={"episode": i})`` can pick from."""
        return len(self.tasks)

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """The current first-person flat-shaded view (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array" or self.episode is None:
            return None
        out: NDArray[np.uint8] = self._observation()["rgb"]
        return out


def make_objectnav(
    seed: int = 0,
    episodes: int = 100,
    per_house: int = 10,
    max_steps: int = OBJECTNAV_MAX_STEPS,
    goals: str | Sequence[str] | None = None,
    **kwargs: Any,
) -> ObjectNavEnv:
    """HSPNav-style ObjectNav on procedural houses with geometry.

    ``goals="paper"``: the test set's category mix (:func:`goal_mix`), or one category per episode.
    """
    if isinstance(goals, str):
        if goals != "paper":
            raise ConfigError("goals", goals, fix="'paper' (HSPNav's test mix) or one category per episode")
        goals = goal_mix(episodes, seed=seed)
    return ObjectNavEnv(ObjectNavTasks(seed, episodes, per_house, goals=goals), max_steps=max_steps, **kwargs)
