"""The simulated assistant: ask rules with a query budget, and direct intervention.

Rules (AKCR-AH Sec. 3.4, after VNLA's ``AskOracle``), each on or off, checked in this order; the first
that fires asks, and only while budget is left:

- arrive: at a goal viewpoint, but the policy's highest-probability action (the action taken when no
  distribution is given) is not stop;
- deviate: more than ``deviate`` metres (δ) from the teacher path (to its closest viewpoint);
- uncertain: H(uniform) − H(policy) < ``uncertain`` (ε, natural log), both over the **valid** actions
  only (the env's action mask): a masked policy spreads over the moves it has, not the whole vector;
- unmoved: the agent has not left its viewpoint for the last ``unmoved`` (μ) steps (stays, invalid moves);
- why_not: budget left ≥ remaining steps (VNLA only).

:data:`PRESETS` names the two rule sets: ``"akcr"``, the paper's four (δ = 8, ε = 1, μ = 9, arrive;
Sec. 6.1.2), the default; ``"vnla"``, the same four plus VNLA's "why_not".

When the assistant helps, the next single step of the shortest path replaces the agent's action
(AKCR-AH's direct intervention a_t = a_t^D with k = 1 action per request, Sec. 3.4 / 6.1.2).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError

from .nav_env import GraphNavEnv
from .teacher import off_path, shortest_path_action

AKCR_BUDGET = 10
"""AKCR-AH Sec. 3.4 / 6.1.2: maximum query budget B0 = 10."""
RULES = ("arrive", "deviate", "uncertain", "unmoved", "why_not")
"""The ask rules, in the order they are checked."""
PROBABILITY_TOLERANCE = 1e-3
"""How far from 1 a policy's probabilities may sum (float32 softmax outputs)."""


@dataclass(frozen=True)
class AskRules:
    """Which ask rules are on, and their thresholds; the defaults are AKCR-AH's (Sec. 6.1.2).

    Attributes:
        deviate: δ, metres off the teacher path (8; ``None`` turns the rule off).
        uncertain: ε, entropy gap threshold in nats (1).
        unmoved: μ, steps without leaving a viewpoint (9).
        arrive: At a goal but not stopping.
        why_not: Spend what is left at the end (VNLA's fifth rule; off in AKCR-AH).
        budget: B0, queries per episode (10).
    """

    deviate: float | None = 8.0
    uncertain: float | None = 1.0
    unmoved: int | None = 9
    arrive: bool = True
    why_not: bool = False
    budget: int = AKCR_BUDGET

    def __post_init__(self) -> None:
        if self.budget < 0:
            raise ConfigError("budget", self.budget, fix="a budget is >= 0")
        if self.unmoved is not None and self.unmoved < 1:
            raise ConfigError("unmoved", self.unmoved, fix="at least 1 step (or None to turn the rule off)")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> AskRules:
        """The named rule set of :data:`PRESETS`, with ``overrides`` (e.g. ``budget=0``)."""
        if name not in PRESETS:
            raise ConfigError("rules", name, fix=f"one of {', '.join(PRESETS)}")
        return replace(PRESETS[name], **overrides)


PRESETS = {"akcr": AskRules(), "vnla": AskRules(why_not=True)}
"""AKCR-AH's four rules; VNLA's five (``verbal_hard.json``: the same thresholds, "why_not" on)."""


def entropy(p: Sequence[float] | np.ndarray) -> float:
    """Shannon entropy in nats of a (renormalised) distribution."""
    a = np.asarray(p, dtype=np.float64)
    a = a[a > 0] / a.sum()
    return float(-(a * np.log(a)).sum())


def check_probs(probs: Sequence[float] | np.ndarray, size: int) -> NDArray[np.float64]:
    """``probs`` as an array, checked: one entry per action, none negative, summing to 1."""
    p = np.asarray(probs, dtype=np.float64)
    if p.shape != (size,):
        raise ConfigError("policy_probs", f"shape {p.shape}", fix=f"one probability per action ({size})")
    if not np.isfinite(p).all() or (p < 0).any():
        raise ConfigError("policy_probs", p.min(), fix="probabilities are finite and >= 0")
    if abs(p.sum() - 1.0) > PROBABILITY_TOLERANCE:
        raise ConfigError("policy_probs", f"sum {p.sum():.4f}", fix="probabilities sum to 1 (a softmax)")
    return p


class Assistant:
    """Decides when to help, keeping the budget and a count per rule.

    Args:
        rules: Thresholds and switches (AKCR-AH's by default).
    """

    def __init__(self, rules: AskRules | None = None) -> None:
        self.rules = rules or AskRules()
        self.budget = self.rules.budget
        self.asked: list[str] = []

    def reset(self) -> None:
        """A new episode: full budget."""
        self.budget = self.rules.budget
        self.asked = []

    @property
    def counts(self) -> dict[str, int]:
        """Requests this episode per rule (every rule named, zeros included)."""
        seen = Counter(self.asked)
        return {rule: seen[rule] for rule in RULES}

    def reason(self, env: GraphNavEnv, action: int, probs: Sequence[float] | np.ndarray | None = None) -> str | None:
        """The first rule that fires for the agent's ``action`` (and its distribution over actions), or None.

        Raises:
            ConfigError: ``probs`` is not a distribution over the env's actions.
        """
        s = env.state
        if s is None or self.budget <= 0:
            return None
        r = self.rules
        p = None if probs is None else check_probs(probs, int(env.action_space.n))  # type: ignore[attr-defined]
        chosen = action if p is None else int(np.argmax(p))
        if r.arrive and env.at_goal(s.node) and not env.is_stop(chosen):
            return "arrive"
        if r.deviate is not None and off_path(s) > r.deviate:
            return "deviate"
        if r.uncertain is not None and p is not None:
            valid = p[env.action_mask() > 0]
            if valid.size > 1 and valid.sum() > 0 and np.log(valid.size) - entropy(valid) < r.uncertain:
                return "uncertain"
        if r.unmoved is not None and len(s.history) > r.unmoved and len(set(s.history[-r.unmoved - 1 :])) == 1:
            return "unmoved"
        if r.why_not and self.budget >= env.max_steps - s.steps:
            return "why_not"
        return None

    def consult(
        self,
        env: GraphNavEnv,
        action: int,
        probs: Sequence[float] | np.ndarray | None = None,
        teacher: Callable[[GraphNavEnv], int] = shortest_path_action,
    ) -> tuple[int, str | None]:
        """The action to take: the teacher's single step when a rule fires and budget is left (then spent)."""
        why = self.reason(env, action, probs)
        if why is None:
            return action, None
        self.budget -= 1
        self.asked.append(why)
        return teacher(env), why


class AskForHelp(gym.Wrapper[Any, Any, Any, Any]):
    """Direct intervention: before each step the assistant may replace the agent's action with the teacher's.

    Set :attr:`policy_probs` to the agent's distribution over actions before ``step`` (the runner does,
    from an agent's ``action_probs``) to let the "uncertain" and "arrive" rules see it. ``info["asked"]``
    names the rule that fired (or None), ``info["budget"]`` the queries left, ``info["asks"]`` the requests
    so far this episode and ``info["ask_counts"]`` them per rule.

    Args:
        env: A graph navigation env (either action layout).
        rules: An :class:`AskRules` or a preset's name (``"akcr"``, ``"vnla"``).
    """

    def __init__(self, env: gym.Env[Any, Any], rules: AskRules | str | None = None) -> None:
        super().__init__(env)
        if not isinstance(env.unwrapped, GraphNavEnv):
            raise ConfigError("env", type(env.unwrapped).__name__, fix="AskForHelp wraps a graph navigation env")
        self.assistant = Assistant(AskRules.preset(rules) if isinstance(rules, str) else rules)
        self.policy_probs: Sequence[float] | np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the environment and refill the budget."""
        self.assistant.reset()
        obs, info = self.env.reset(**kwargs)
        self.policy_probs = None
        info["budget"], info["asks"], info["ask_counts"] = self.assistant.budget, 0, self.assistant.counts
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step with the agent's action, or the teacher's when the assistant helps."""
        base = self.env.unwrapped
        assert isinstance(base, GraphNavEnv)
        action, why = self.assistant.consult(base, int(action), self.policy_probs)
        self.policy_probs = None
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["asked"], info["budget"], info["action"] = why, self.assistant.budget, action
        info["asks"], info["ask_counts"] = len(self.assistant.asked), self.assistant.counts
        return obs, reward, terminated, truncated, info
