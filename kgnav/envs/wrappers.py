"""Wrappers that add to ``info``: the teacher's privileged signals (``teacher``).

Agents never read an environment's state; what imitation needs of the teacher comes through
:class:`TeacherSignals` as a :class:`~kgnav.contract.TeacherSignal` in ``info["teacher"]`` after
``reset`` and after every step that does not end the episode. Wrappers are named in kgnav's registry
(``kgnav run --wrapper NAME``); :func:`wrap` applies them by name.

Examples:
    >>> from kgnav.envs import make
    >>> env = wrap(make("house", episodes=2), ["teacher"])
    >>> obs, info = env.reset(seed=0, options={"episode": 0})
    >>> info["teacher"].action == info["teacher"].shortest or info["teacher"].action in range(512)
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from kgnav.contract import TeacherSignal
from kgnav.errors import ConfigError
from kgnav.graph.grid import STAY
from kgnav.registry import get

from .grid_env import GridNavEnv
from .nav_env import GraphNavEnv
from .teacher import grid_teacher_action, off_path, r2r_teacher_action, shortest_path_action, stop_action

__all__ = ["TeacherSignals", "teacher_signal", "wrap"]


def teacher_signal(env: gym.Env[Any, Any]) -> TeacherSignal:
    """The teacher's signals for the running episode of a graph or grid environment."""
    base = env.unwrapped
    if isinstance(base, GraphNavEnv):
        s = base.state
        if s is None:
            raise ConfigError("teacher", "no episode", fix="reset the environment first")
        distance = np.full(base.goal_stop, np.inf)
        distance[: s.goal_distance.size] = s.goal_distance
        return TeacherSignal(
            action=r2r_teacher_action(base),
            shortest=shortest_path_action(base),
            stop=stop_action(base),
            at_goal=base.at_goal(s.node),
            goal_distance=distance,
            off_path=off_path(s),
            goal_room=s.task.room,
        )
    from .objectnav import ObjectNavEnv
    from .objectnav_teacher import objectnav_teacher_action, subgoal_teacher_action, subgoal_values

    if isinstance(base, ObjectNavEnv):
        if base.episode is None:
            raise ConfigError("teacher", "no episode", fix="reset the environment first")
        values = subgoal_values(base) if base.actions == "subgoal" else None
        action = objectnav_teacher_action(base) if values is None else subgoal_teacher_action(base, values)
        return TeacherSignal(
            action=action,
            shortest=action,
            stop=base.stop_action,
            at_goal=base._distance() == 0.0,
            goal_distance=np.zeros(0),
            values=values,
        )
    if isinstance(base, GridNavEnv):
        action = grid_teacher_action(base)
        return TeacherSignal(
            action=action, shortest=action, stop=STAY, at_goal=base.within(base.state), goal_distance=np.zeros(0)
        )
    raise ConfigError("env", type(base).__name__, fix="the teacher wrapper takes a graph, grid or objectnav env")


class TeacherSignals(gym.Wrapper[Any, Any, Any, Any]):
    """Adds ``info["teacher"]`` (a :class:`~kgnav.contract.TeacherSignal`) while the episode runs."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        from .objectnav import ObjectNavEnv

        if not isinstance(env.unwrapped, GraphNavEnv | GridNavEnv | ObjectNavEnv):
            raise ConfigError(
                "env", type(env.unwrapped).__name__, fix="the teacher wrapper takes a graph or grid navigation env"
            )
        super().__init__(env)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset and add the teacher's signals."""
        obs, info = self.env.reset(**kwargs)
        info["teacher"] = teacher_signal(self.env)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and, unless the episode ended, add the teacher's signals for the next decision."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not (terminated or truncated):
            info["teacher"] = teacher_signal(self.env)
        return obs, reward, terminated, truncated, info


def wrap(env: gym.Env[Any, Any], names: Sequence[str]) -> gym.Env[Any, Any]:
    """``env`` inside the registered wrappers ``names``, the first innermost."""
    for name in names:
        env = get("wrapper", name)(env)
    return env
