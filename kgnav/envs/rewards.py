"""The papers' reward functions, as free functions and as Gymnasium wrappers.

The graph environments return the AZHP low-level reward; :class:`HSPNavReward` and
:class:`AZHPHighLevelReward` re-derive theirs from ``info`` (``distance``, ``previous_distance``,
``success``, ``stopped``, ``passed_goal``, the metres moved). The grid world returns SF-ODNav's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym

AZHP_STOP_REWARD = 10.0
"""AZHP Sec. 3.4: +10 for stopping at the target location, -10 for stopping elsewhere."""
AZHP_PASS_PENALTY = -10.0
"""AZHP Sec. 3.4: -10 for passing the target location without stopping."""


def azhp_low_level(
    previous_distance: float, distance: float, stopped: bool, success: bool, passed_goal: bool = False
) -> float:
    """AZHP low-level reward r_t^L (AZHP Sec. 3.4, "Hierarchical reinforcement learning").

    (i) −(dis_t − dis_{t−1}) while moving; (ii) ±10 on stopping at / away from the target;
    (iii) −10 for passing the target without stopping.

    Examples:
        >>> azhp_low_level(5.0, 3.0, stopped=False, success=False)
        2.0
        >>> azhp_low_level(1.0, 1.0, stopped=True, success=True)
        10.0
    """
    if stopped:
        return AZHP_STOP_REWARD if success else -AZHP_STOP_REWARD
    reward = -(distance - previous_distance)
    return reward + (AZHP_PASS_PENALTY if passed_goal else 0.0)


def azhp_high_level(low_level_rewards: Sequence[float]) -> float:
    """AZHP high-level reward r_t^H = Σ_{t=start}^{end} r_t^L over the sub-goal's interval (AZHP Sec. 3.4)."""
    return float(sum(low_level_rewards))


@dataclass(frozen=True)
class HSPNavRewardConfig:
    """HSPNav eq. (2) constants (HSPNav Sec. III-A).

    Attributes:
        time_penalty: R_p = −0.01 per step.
        collision_penalty: R_c = −0.25 when a move is shorter than ``collision_step``.
        collision_step: 0.125 m.
        success_reward: R_succ = +10 when stopping within ``success_distance``.
        success_distance: 1.0 m.
    """

    time_penalty: float = -0.01
    collision_penalty: float = -0.25
    collision_step: float = 0.125
    success_reward: float = 10.0
    success_distance: float = 1.0


def hspnav_reward(
    moved: float,
    previous_distance: float,
    distance: float,
    stopped: bool,
    cfg: HSPNavRewardConfig | None = None,
    *,
    move: bool = True,
    succeeded: bool | None = None,
) -> float:
    """HSPNav eq. (2): R_t = R_p + R_c + ΔD_t + R_succ.

    Args:
        moved: Metres the robot moved this step (R_c when below 0.125 m).
        previous_distance: Distance to the closest target object before the step.
        distance: The same after the step (ΔD_t = previous − current).
        stopped: Whether the robot executed stop (R_succ when within 1.0 m of the target).
        cfg: The constants (the paper's by default).
        move: Whether the step tried to move (R_c punishes a move cut short; a turn in place is no collision).
        succeeded: The env's own success rule for a stop (ObjectNav: within 1.0 m and visible); ``None``:
            ``distance < success_distance``.

    Examples:
        >>> round(hspnav_reward(0.25, 3.0, 2.75, stopped=False), 3)
        0.24
        >>> round(hspnav_reward(0.0, 0.8, 0.8, stopped=True), 3)
        9.74
    """
    c = cfg or HSPNavRewardConfig()
    reward = c.time_penalty + (previous_distance - distance)
    if move and moved < c.collision_step:
        reward += c.collision_penalty
    success = distance < c.success_distance if succeeded is None else succeeded
    if stopped and success:
        reward += c.success_reward
    return reward


SFODNAV_STEP_REWARD = -0.04
"""SF-ODNav Sec. III-C: −0.04 per step."""
SFODNAV_GOAL_REWARD = 1.0
"""SF-ODNav Sec. III-C: +1 for reaching the goal."""


def sfodnav_reward(reached_goal: bool) -> float:
    """SF-ODNav's standard grid-world reward: −0.04 per step, +1 at the goal (SF-ODNav Sec. III-C)."""
    return SFODNAV_GOAL_REWARD if reached_goal else SFODNAV_STEP_REWARD


class HSPNavReward(gym.Wrapper[Any, Any, Any, Any]):
    """Replaces a graph environment's reward with HSPNav eq. (2)."""

    def __init__(self, env: gym.Env[Any, Any], cfg: HSPNavRewardConfig | None = None) -> None:
        super().__init__(env)
        self.cfg = cfg or HSPNavRewardConfig()

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step; the reward is HSPNav eq. (2) from the step's info."""
        obs, _, terminated, truncated, info = self.env.step(action)
        reward = hspnav_reward(
            info.get("moved", 0.0), info["previous_distance"], info["distance"], info["stopped"], self.cfg
        )
        return obs, reward, terminated, truncated, info


class AZHPHighLevelReward(gym.Wrapper[Any, Any, Any, Any]):
    """Accumulates AZHP's low-level rewards over a sub-goal's interval (AZHP Sec. 3.4).

    Call :meth:`end_subgoal` when the high-level policy picks a new sub-goal: it returns
    r^H = Σ r^L over the interval just ended and starts a new one.
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.interval: list[float] = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset and start an empty interval."""
        self.interval = []
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step; ``info["high_level_reward"]`` is r^H of the interval so far."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.interval.append(float(reward))
        info["high_level_reward"] = azhp_high_level(self.interval)
        return obs, reward, terminated, truncated, info

    def end_subgoal(self) -> float:
        """r^H of the interval just ended."""
        total, self.interval = azhp_high_level(self.interval), []
        return total
