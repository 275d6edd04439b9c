"""SF-ODNav's image grid worlds as a Gymnasium environment.

States are (cell, heading) with 1.5 m cells and four headings; actions are forward 1.5 m (0), turn
left 90° (1), stay (2) and turn right 90° (3) (SF-ODNav Sec. III). Observations are the rendered
image of the current state and of the goal state (target-driven navigation). Only choosing "stay" ends
the episode, successful when within 3 cells of the goal in x and in y (SF-ODNav Sec. IV-A); reaching
the goal state pays SF-ODNav's +1 but ends nothing (``end_at_goal=True`` ends the episode there, a
training-time variant, which then scores as a stop). A forward
move into a cell that does not exist is invalid; as in the paper's evaluation it ends the episode as
a failure (``invalid="fail"``), or, as its trajectory generation does, it is refused and the agent
stays where it is (``invalid="stay"``). ``info["valid_actions"]`` says which of the four actions are valid
where the agent stands (on the paper's street-view graph, whether an image lies ahead): every planner that
reads it masks the invalid ones, the same way in every row of a table.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from kgnav import metrics as M
from kgnav.contract import EpisodeRecord, TaskSpec
from kgnav.errors import ConfigError, UnknownComponent
from kgnav.graph.grid import STAY, GridWorld, SubWorld, astar
from kgnav.graph.grid_layouts import ENV1_ROWS, ENV2_842_ROWS, ENV2_ROWS, LAYOUTS, REGIONS

from .grid_images import ImageConfig, images_for
from .rewards import sfodnav_reward

__all__ = ["ENV1_ROWS", "ENV2_842_ROWS", "ENV2_ROWS", "LAYOUTS", "REGIONS", "GridNavEnv", "all_pairs", "layout"]


def layout(name: str) -> GridWorld:
    """An SF-ODNav world (``"env1"``, ``"env2"``, ``"env2-842"``) or region (``"X1"``, ``"X2"``, ``"E1"``-``"E3"``).

    Regions are :class:`~kgnav.graph.grid.SubWorld` views of their world.

    Examples:
        >>> [layout(n).num_states for n in ("env1", "env2", "X1", "X2", "E2", "E3")]
        [2368, 3376, 1320, 1048, 2048, 1328]
    """
    if name in LAYOUTS:
        return GridWorld(LAYOUTS[name], name=name)
    if name in REGIONS:
        world, rows, cols = REGIONS[name]
        return SubWorld(layout(world), rows, cols, name=name)
    raise UnknownComponent("grid world", name, [*LAYOUTS, *REGIONS])


class GridNavEnv(gym.Env[dict[str, NDArray[np.uint8]], np.int64]):
    """Target-driven navigation on an image grid world.

    Args:
        world: A :class:`GridWorld` or a layout name (``"env1"``, ``"env2"``).
        max_steps: Step limit.
        invalid: ``"fail"`` (paper evaluation) or ``"stay"``.
        images: Image size, dressing and appearance variants (``ImageConfig(variants=4)``): each episode
            then draws one variant per state from the env's seeded generator, and a state (the goal too)
            shows that variant whenever it is seen in the episode, as SF-ODNav's all-pairs evaluator shows
            each state in one drawn variant.
        scene_seed: The layout seed of the rendered world (terrain, landmarks, base lighting).
        appearance_seed: Seeds the appearance variants (evaluate on another one for unseen appearances).
        episodes: Number of fixed (start, goal) episodes, drawn from ``episode_seed``, that
            ``reset(options={"episode": i})`` picks from (what ``kgnav run`` iterates over).
        episode_seed: Seed of those episodes.
        end_at_goal: End the episode on reaching the goal state (not SF-ODNav's evaluation).
        render_mode: ``"rgb_array"`` returns the current image.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        world: GridWorld | str = "env1",
        max_steps: int = 100,
        invalid: Literal["fail", "stay"] = "fail",
        images: ImageConfig | None = None,
        scene_seed: int = 0,
        appearance_seed: int = 0,
        episodes: int = 100,
        episode_seed: int = 0,
        end_at_goal: bool = False,
        render_mode: str | None = None,
    ) -> None:
        if invalid not in ("fail", "stay"):
            raise ConfigError("invalid", invalid, fix="use 'fail' or 'stay'")
        if episodes < 1:
            raise ConfigError("episodes", episodes, fix="ask for at least one episode")
        self.world = layout(world) if isinstance(world, str) else world
        self.max_steps, self.invalid, self.render_mode = max_steps, invalid, render_mode
        self.end_at_goal = end_at_goal
        self.images = images_for(self.world, scene_seed, images, appearance_seed)
        self.views = np.zeros(self.world.num_states, np.int64)  # the episode's variant of every state
        shape = (self.images.cfg.height, self.images.cfg.width, 3)
        image = spaces.Box(0, 255, shape, np.uint8)
        self.observation_space = spaces.Dict({"image": image, "goal": image})  # type: ignore[assignment]
        self.action_space = spaces.Discrete(4)
        self.state = self.goal = self.start = 0
        self.steps = self.invalid_moves = 0
        self.path: list[int] = []
        n = self.world.num_states
        rng = np.random.default_rng(episode_seed)
        starts = rng.integers(n, size=episodes)
        goals = (starts + 1 + rng.integers(n - 1, size=episodes)) % n  # never the start
        self.episodes = list(zip(starts.tolist(), goals.tolist(), strict=True))

    def replica(self) -> GridNavEnv:
        """Another environment over the same world and rendered images (for lock-step copies)."""
        twin = copy.copy(self)
        twin.path, twin._np_random, twin._np_random_seed = [], None, None
        return twin

    @property
    def num_episodes(self) -> int:
        """How many fixed episodes ``reset(options={"episode": i})`` can pick from."""
        return len(self.episodes)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """New episode: ``options={"episode": i}``, ``options={"start": s, "goal": g}`` or seeded random states."""
        super().reset(seed=seed)
        options = dict(options or {})
        n = self.world.num_states
        if options.get("episode") is not None:
            i = int(options.pop("episode"))
            if not 0 <= i < len(self.episodes):
                raise ConfigError("episode", i, fix=f"choose an episode in 0..{len(self.episodes) - 1}")
            options.setdefault("start", self.episodes[i][0])
            options.setdefault("goal", self.episodes[i][1])
        self.start = int(options.get("start", self.np_random.integers(n)))
        self.goal = int(options.get("goal", self.np_random.integers(n)))
        for name, value in (("start", self.start), ("goal", self.goal)):
            if not 0 <= value < n:
                raise ConfigError(name, value, fix=f"a state in 0..{n - 1}")
        self.state, self.steps, self.invalid_moves, self.path = self.start, 0, 0, [self.start]
        count = self.images.cfg.variants
        self.views = self.np_random.integers(count, size=n) if count > 1 else np.zeros(n, np.int64)
        info = self._info(False, False)
        info["task"] = TaskSpec(
            kind="grid",
            num_actions=4,
            stop_action=STAY,
            node_actions=0,
            object_stop=False,
            success="cells",
            max_steps=self.max_steps,
            episode_id=f"{self.world.name}-{self.start}-{self.goal}",
            scene=self.world.name or "grid",
        )
        return self._obs(), info

    def step(self, action: np.int64 | int) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Apply an action (see the module docstring)."""
        a = int(action)
        if not 0 <= a < 4:
            raise ConfigError("action", a, fix="0 forward, 1 left, 2 stay, 3 right")
        self.steps += 1
        nxt = self.world.step(self.state, a)
        invalid = nxt is None
        self.invalid_moves += invalid
        terminated = a == STAY or (invalid and self.invalid == "fail")
        if nxt is not None:
            self.state = nxt
            self.path.append(nxt)
        reached = self.state == self.goal
        ended_at_goal = reached and self.end_at_goal
        terminated = terminated or ended_at_goal
        truncated = not terminated and self.steps >= self.max_steps
        info = self._info(invalid, a == STAY or ended_at_goal)
        if terminated or truncated:
            scored = (a == STAY or ended_at_goal) and not (invalid and self.invalid == "fail")
            info["episode"] = self.record(finished=scored, stopped=a == STAY)
        return self._obs(), sfodnav_reward(reached), terminated, truncated, info

    def within(self, state: int) -> bool:
        """Whether choosing "stay" at ``state`` succeeds (SF-ODNav Sec. IV-A)."""
        return bool(M.grid_success(self.world.cell_of(state), self.world.cell_of(self.goal), True))

    def record(self, finished: bool, stopped: bool) -> EpisodeRecord:
        """The episode as an :class:`~kgnav.contract.EpisodeRecord` (``info["episode"]`` at its end).

        Hop lengths and distances are in actions; ``finished`` is whether the final state is scored (the
        agent chose "stay", or reached the goal, without a failing invalid move).
        """
        (gr, gc) = self.world.cell_of(self.goal)
        cells = [self.world.cell_of(v) for v in self.path]
        optimal = self.optimal_steps()
        return EpisodeRecord(
            kind="grid",
            instr_id=f"{self.world.name}-{self.start}-{self.goal}",
            scan=self.world.name or "grid",
            target=None,
            trajectory=tuple(str(v) for v in self.path),
            nodes=tuple(self.path),
            hop_lengths=(1.0,) * (len(self.path) - 1),
            goal_distances=tuple(float(max(abs(r - gr), abs(c - gc))) for r, c in cells),
            at_goal=tuple(self.within(v) for v in self.path),
            shortest=float(optimal),
            steps=self.steps,
            stopped=stopped,
            finished=finished,
            invalid=self.invalid_moves,
            optimal_steps=optimal,
        )

    def _obs(self) -> dict[str, NDArray[np.uint8]]:
        return {
            "image": self.images(self.state, int(self.views[self.state])).copy(),
            "goal": self.images(self.goal, int(self.views[self.goal])).copy(),
        }

    def _info(self, invalid: bool, stopped: bool) -> dict[str, Any]:
        cell, goal = self.world.cell_of(self.state), self.world.cell_of(self.goal)
        success = M.grid_success(cell, goal, stopped) if not (invalid and self.invalid == "fail") else 0.0
        return {
            "state": self.state,
            "goal_state": self.goal,
            "cell": cell,
            "invalid": invalid,
            "success": success,
            "steps": self.steps,
            "valid_actions": self.world.valid[self.state],
        }

    def optimal_steps(self) -> int:
        """A* steps from the start to the goal state (the path-ratio reference)."""
        return len(astar(self.world, self.start, self.goal)) - 1

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """The current image (``render_mode="rgb_array"``)."""
        return np.array(self.images(self.state)) if self.render_mode == "rgb_array" else None


def all_pairs(world: GridWorld, rng: np.random.Generator, n: int | None = None) -> Sequence[tuple[int, int]]:
    """(start, goal) pairs for SF-ODNav's all-pairs evaluation: all of them, or ``n`` drawn at random."""
    s = world.num_states
    if n is None:
        return [(a, b) for a in range(s) for b in range(s) if a != b]
    starts, goals = rng.integers(s, size=n), rng.integers(s, size=n)
    return list(zip(starts.tolist(), goals.tolist(), strict=True))
