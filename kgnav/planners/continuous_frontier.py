"""Frontier exploration on the continuous ``objectnav`` env, from observations only.

The explorer builds its own top-down map (:class:`~kgnav.graph.semantic_map.SemanticMap` at 0.1 m around
the start) from each frame's depth, labels and pose: floor cells are free, walls and objects obstacles
(grown by the robot's radius). While no cell of the goal category is on the map it heads for the nearest
frontier (a free cell next to unknown space); once one is, it heads there and stops within 1 m of it,
facing it. Paths are the distance field over the known free cells (8-connected), replanned every few steps
or when the target changes; the robot turns 30° towards the next waypoint and moves when within 20° of it.
A move that gets nowhere marks the cell ahead as blocked. The camera never sees the floor within ~1.7 m
(its vertical field of view from 1.25 m), so unknown space within 2 m of the path is treated as free
and never as a frontier.

With ``relatedness`` (one score in [0, 1] per label and goal category, e.g. the knowledge planner's room
prior), exploration is knowledge-guided: frontier cells within ``reach`` m of an observed object whose label
scores at least ``lead`` for the goal are preferred (the nearest of them), the nearest frontier otherwise.

A first baseline, not a tuned one: on the first 10 episodes of seed 0 it succeeds once and covers about
8 m in 500 steps (much of its time goes to turning towards waypoints); random succeeds in none.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.ndimage as ndi
from numpy.typing import NDArray

from kgnav.contract import TaskSpec
from kgnav.graph.semantic_map import Camera, SemanticMap

__all__ = ["ContinuousFrontier"]

STOP, MOVE, LEFT, RIGHT = 0, 1, 2, 3


class ContinuousFrontier:
    """See the module docstring.

    Args:
        task: The episode's task (its vocabulary names label ids: 0 floor, 1 wall, then the classes).
        camera: The env's camera (its defaults).
        resolution: Map cell (m).
        size: Map side (m), centred on the start.
        replan: Steps between replanning.
        relatedness: ``(goal categories, labels)`` scores of each label for each goal (``None``: plain frontiers).
        lead: Score from which an object leads the search.
        reach: Distance (m) from a leading object within which frontier cells are preferred.
    """

    def __init__(
        self,
        task: TaskSpec,
        camera: Camera | None = None,
        resolution: float = 0.1,
        size: float = 40.0,
        replan: int = 4,
        relatedness: NDArray[np.float64] | None = None,
        lead: float = 0.5,
        reach: float = 2.0,
    ) -> None:
        from kgnav.goals import GOAL_CLASSES, GOALS

        self.task, self.camera, self.resolution, self.replan = task, camera or Camera(), resolution, replan
        self.relatedness, self.lead, self.reach = relatedness, lead, reach
        self.cells = int(size / resolution)
        labels = list(task.vocabulary.labels)
        self.goal_ids = {
            g: [labels.index(c) for c in GOAL_CLASSES[name] if c in labels] for g, name in enumerate(GOALS)
        }
        self.map: SemanticMap | None = None
        self.field: NDArray[np.float64] | None = None
        self.since = 0
        self.last: tuple[float, float, float] | None = None
        self.blocked: NDArray[np.bool_] | None = None
        self.target_kind = ""

    def begin(self, observation: dict[str, Any]) -> None:
        """A new episode: an empty map centred on the start."""
        x, y, _ = (float(v) for v in observation["pose"])
        half = self.cells * self.resolution / 2
        self.map = SemanticMap(
            (self.cells, self.cells),
            (x - half, y - half),
            self.resolution,
            classes=len(self.task.vocabulary.labels),
            camera=self.camera,
        )
        self.blocked = np.zeros((self.cells, self.cells), bool)
        self.visited = np.zeros((self.cells, self.cells), bool)
        self.field, self.since, self.last, self.target_kind = None, 0, None, ""

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        assert self.map is not None
        r = int((y - self.map.origin[1]) // self.resolution)
        c = int((x - self.map.origin[0]) // self.resolution)
        return min(max(r, 0), self.cells - 1), min(max(c, 0), self.cells - 1)

    def act(self, observation: dict[str, Any]) -> int:
        """The next action (see the module docstring)."""
        if self.map is None:
            self.begin(observation)
        assert self.map is not None and self.blocked is not None
        pose = (float(observation["pose"][0]), float(observation["pose"][1]), float(observation["pose"][2]))
        if self.last is not None and self._moved_nowhere(pose):
            r, c = self._cell(pose[0] + 0.3 * math.cos(pose[2]), pose[1] + 0.3 * math.sin(pose[2]))
            self.blocked[max(0, r - 1) : r + 2, max(0, c - 1) : c + 2] = True
            self.field = None
        self.map.integrate(
            observation["depth"][..., 0], observation["semantic_top3"], observation["semantic_conf"], pose
        )
        top = self.map.labels[..., 0]
        seen = self.map.observed
        goal = seen & np.isin(top, self.goal_ids[int(observation["goal"])])
        here = self._cell(pose[0], pose[1])
        if goal.any():
            rows, cols = np.nonzero(goal)
            d = np.hypot(rows - here[0], cols - here[1]) * self.resolution
            k = int(np.argmin(d))
            if d[k] <= 1.0:
                off = self._offset(pose, rows[k], cols[k])
                self.last = pose
                if abs(off) <= math.radians(40):
                    return STOP
                return LEFT if off > 0 else RIGHT
        self.visited[max(0, here[0] - 2) : here[0] + 3, max(0, here[1] - 2) : here[1] + 3] = True
        kind = "goal" if goal.any() else "frontier"
        if self.field is None or self.since >= self.replan or kind != self.target_kind:
            obstacle = seen & (top != 0) & (top >= 0)
            grown = ndi.binary_dilation(obstacle | self.blocked, iterations=2)  # the 0.18 m radius, at 0.1 m
            unknown = ~seen & ~self.visited
            # the camera never sees the floor within ~1.7 m: unknown space that close to the path is its blind
            # spot, crossed freely and never a frontier
            blind = unknown & (ndi.distance_transform_edt(~self.visited) * self.resolution <= 2.0)
            known_free = (seen & (top == 0)) | self.visited
            free = (known_free | blind) & ~grown
            free[here] = True
            if goal.any():
                target = ndi.binary_dilation(goal, iterations=int(0.8 / self.resolution)) & free
            else:
                target = known_free & free & ndi.binary_dilation(unknown & ~blind, iterations=1)
                target = self._led(target, seen, top, int(observation["goal"]))
            self.field = self._distances(free, target)
            self.since, self.target_kind = 0, kind
        self.since += 1
        action = self._steer(pose, here)
        self.last = pose
        return action

    def _led(
        self, frontier: NDArray[np.bool_], seen: NDArray[np.bool_], top: NDArray[np.integer], goal: int
    ) -> NDArray[np.bool_]:
        """The frontier cells near an object that leads to the goal, where there are any; else all of them."""
        if self.relatedness is None or not frontier.any():
            return frontier
        score = self.relatedness[goal]
        leading = seen & (top >= 2) & (score[np.clip(top, 0, len(score) - 1)] >= self.lead)
        if not leading.any():
            return frontier
        near = ndi.distance_transform_edt(~leading) * self.resolution <= self.reach
        led = frontier & near
        return led if led.any() else frontier

    def _moved_nowhere(self, pose: tuple[float, float, float]) -> bool:
        assert self.last is not None
        return math.hypot(pose[0] - self.last[0], pose[1] - self.last[1]) < 1e-6 and abs(pose[2] - self.last[2]) < 1e-6

    def _offset(self, pose: tuple[float, float, float], row: float, col: float) -> float:
        assert self.map is not None
        x = self.map.origin[0] + (col + 0.5) * self.resolution
        y = self.map.origin[1] + (row + 0.5) * self.resolution
        return (math.atan2(y - pose[1], x - pose[0]) - pose[2] + math.pi) % (2 * math.pi) - math.pi

    def _distances(self, free: NDArray[np.bool_], target: NDArray[np.bool_]) -> NDArray[np.float64]:
        from kgnav.envs.house_raster import geodesic

        if not target.any():
            return np.full(free.shape, np.inf)
        out: NDArray[np.float64] = geodesic(free, target, self.resolution, within=0.0).astype(np.float64)
        return out

    def _steer(self, pose: tuple[float, float, float], here: tuple[int, int]) -> int:
        field = self.field
        assert field is not None
        row, col = here
        if not np.isfinite(field[row, col]):
            return LEFT  # nowhere known to go: look around
        for _ in range(5):  # a waypoint 0.5 m down the distance field
            r0, c0 = max(0, row - 1), max(0, col - 1)
            window = field[r0 : row + 2, c0 : col + 2]
            i, j = np.unravel_index(int(np.argmin(window)), window.shape)
            if window[i, j] >= field[row, col]:
                break
            row, col = r0 + int(i), c0 + int(j)
        if (row, col) == here:
            return LEFT
        off = self._offset(pose, row, col)
        if abs(off) <= math.radians(20):
            return MOVE
        return LEFT if off > 0 else RIGHT
