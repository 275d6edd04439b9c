"""The simulated assistant: ask rules with a query budget, and direct intervention.

Rules (VNLA's ``AskOracle``, AKCR-AH Sec. 3.5), each on or off, checked in this order; the first that
fires asks, and only while budget is left:

- arrive: at a goal but the agent's action is not stop;
- deviate: more than ``deviate`` metres from the teacher path (to its closest viewpoint);
- uncertain: H(uniform) − H(policy) < ``uncertain`` (natural log), i.e. the agent is confused;
- unmoved: the same viewpoint for the last ``unmoved`` steps;
- why_not: budget left ≥ remaining steps.

When the assistant helps, the teacher's action replaces the agent's (AKCR-AH: a_t = a_t^D).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from kgnav.errors import ConfigError

from .nav_env import GraphNavEnv
from .teacher import off_path, r2r_teacher_action

AKCR_BUDGET = 10
"""AKCR-AH Sec. 3.5: maximum query budget B0 = 10."""


@dataclass(frozen=True)
class AskRules:
    """Which ask rules are on, and their thresholds (VNLA ``verbal_hard.json`` defaults).

    Attributes:
        deviate: Metres off the teacher path (8.0; ``None`` turns the rule off).
        uncertain: Entropy gap threshold (1.0).
        unmoved: Steps at one viewpoint (9).
        arrive: At a goal but not stopping.
        why_not: Spend what is left at the end.
        budget: B0, queries per episode (AKCR-AH: 10).
    """

    deviate: float | None = 8.0
    uncertain: float | None = 1.0
    unmoved: int | None = 9
    arrive: bool = True
    why_not: bool = True
    budget: int = AKCR_BUDGET

    def __post_init__(self) -> None:
        if self.budget < 0:
            raise ConfigError("budget", self.budget, fix="a budget is >= 0")


def entropy(p: Sequence[float] | np.ndarray) -> float:
    """Shannon entropy in nats of a (renormalised) distribution."""
    a = np.asarray(p, dtype=np.float64)
    a = a[a > 0] / a.sum()
    return float(-(a * np.log(a)).sum())


class Assistant:
    """Decides when to help, keeping the budget.

    Args:
        rules: Thresholds and switches.
    """

    def __init__(self, rules: AskRules | None = None) -> None:
        self.rules = rules or AskRules()
        self.budget = self.rules.budget
        self.asked: list[str] = []

    def reset(self) -> None:
        """A new episode: full budget."""
        self.budget = self.rules.budget
        self.asked = []

    def reason(self, env: GraphNavEnv, action: int, probs: Sequence[float] | None = None) -> str | None:
        """The first rule that fires for the agent's ``action`` (and its nav distribution), or None."""
        s = env.state
        if s is None or self.budget <= 0:
            return None
        r = self.rules
        if r.arrive and env.at_goal(s.node) and action < env.stop_action:
            return "arrive"
        if r.deviate is not None and off_path(s) > r.deviate:
            return "deviate"
        confused = probs is not None and len(probs) > 1 and np.log(len(probs)) - entropy(probs) < (r.uncertain or 0)
        if r.uncertain is not None and confused:
            return "uncertain"
        if r.unmoved is not None and len(s.history) >= r.unmoved and len(set(s.history[-r.unmoved :])) == 1:
            return "unmoved"
        if r.why_not and self.budget >= env.max_steps - s.steps:
            return "why_not"
        return None

    def consult(self, env: GraphNavEnv, action: int, probs: Sequence[float] | None = None,
                teacher: Callable[[GraphNavEnv], int] = r2r_teacher_action) -> tuple[int, str | None]:  # fmt: skip
        """The action to take: the teacher's when a rule fires and budget is left (then spent)."""
        why = self.reason(env, action, probs)
        if why is None:
            return action, None
        self.budget -= 1
        self.asked.append(why)
        return teacher(env), why


class AskForHelp(gym.Wrapper[Any, Any, Any, Any]):
    """Direct intervention: before each step the assistant may replace the agent's action with the teacher's.

    Set :attr:`policy_probs` to the agent's navigation distribution before ``step`` to let the
    "uncertain" rule see it. ``info["asked"]`` names the rule that fired (or None) and
    ``info["budget"]`` the queries left.
    """

    def __init__(self, env: gym.Env[Any, Any], rules: AskRules | None = None) -> None:
        super().__init__(env)
        if not isinstance(env.unwrapped, GraphNavEnv):
            raise ConfigError("env", type(env.unwrapped).__name__, fix="AskForHelp wraps a graph navigation env")
        self.assistant = Assistant(rules)
        self.policy_probs: Sequence[float] | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the environment and refill the budget."""
        self.assistant.reset()
        obs, info = self.env.reset(**kwargs)
        info["budget"] = self.assistant.budget
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step with the agent's action, or the teacher's when the assistant helps."""
        base = self.env.unwrapped
        assert isinstance(base, GraphNavEnv)
        action, why = self.assistant.consult(base, int(action), self.policy_probs)
        self.policy_probs = None
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["asked"], info["budget"], info["action"] = why, self.assistant.budget, action
        return obs, reward, terminated, truncated, info
