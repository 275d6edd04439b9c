"""Batched rollouts over a :class:`~kgnav.envs.vector.NavVectorEnv`: what training and evaluation share.

:func:`run_episodes` runs a fixed batch of episodes in lock-step to their ends, one batched decision per
step for every running episode (what an update that learns from whole episodes needs);
:func:`stream_episodes` keeps every sub-environment busy, a slot whose episode ends starting the next
(evaluation). Neither imports torch: the decision is the caller's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Decide", "EpisodeTrace", "run_episodes", "stream_episodes"]


@dataclass
class EpisodeTrace:
    """One episode of a batched rollout: what each decision produced, the rewards, the final info.

    Attributes:
        episode: The episode index; ``seed`` its reset seed.
        decisions: ``(step record, row)`` per step: the decision's batched record and this episode's row in it.
        rewards: The environment's reward after each step.
        final: The last ``info`` (``info["episode"]`` is the :class:`~kgnav.contract.EpisodeRecord`).
    """

    episode: int
    seed: int
    decisions: list[tuple[Any, int]] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    final: dict[str, Any] = field(default_factory=dict)


Decide = Callable[[list[int], list[Any], list[dict[str, Any]]], tuple[list[int], Any]]


def run_episodes(
    venv: Any, episodes: Sequence[tuple[int, int]], start: Callable[[int, Any, dict[str, Any]], None], decide: Decide
) -> tuple[list[EpisodeTrace], int]:
    """Run a batch of ``(episode, seed)`` in lock-step to their ends; returns the traces and the env steps.

    Args:
        venv: A :class:`~kgnav.envs.vector.NavVectorEnv` with at least ``len(episodes)`` sub-environments.
        episodes: What to run.
        start: ``start(slot, observation, info)`` at each episode's reset (the agent's ``reset``).
        decide: ``decide(slots, observations, infos) -> (actions, record)``: one batched decision for the
            running episodes; ``record`` is kept with each episode's row.
    """
    obs, infos = venv.begin(episodes)
    traces = [EpisodeTrace(int(e), int(s)) for e, s in episodes]
    for slot, (o, info) in enumerate(zip(obs, infos, strict=True)):
        start(slot, o, info)
    running = list(range(len(episodes)))
    current_obs, current_info = list(obs), list(infos)
    steps = 0
    while running:
        actions, record = decide(running, [current_obs[i] for i in running], [current_info[i] for i in running])
        results = venv.advance(running, actions)
        steps += len(running)
        still = []
        for row, (slot, (o, reward, term, trunc, info)) in enumerate(zip(running, results, strict=True)):
            trace = traces[slot]
            trace.decisions.append((record, row))
            trace.rewards.append(reward)
            current_obs[slot], current_info[slot] = o, info
            if term or trunc:
                trace.final = info
            else:
                still.append(slot)
        running = still
    return traces, steps


def stream_episodes(
    venv: Any,
    episodes: Sequence[tuple[int, int]],
    start: Callable[[int, Any, dict[str, Any]], None],
    decide: Decide,
    finish: Callable[[int, dict[str, Any]], None] | None = None,
) -> tuple[list[dict[str, Any]], int]:
    """Run many ``(episode, seed)`` with every sub-environment kept busy.

    A slot whose episode ends starts the next one in the same step (evaluation rollouts, where no update
    waits for whole batches). Episodes start in the order of ``episodes``; ``finish(slot, final_info)``, if
    given, is called when a slot's episode ends, before the slot starts another.

    Returns the final ``info`` of each episode, in the order of ``episodes``, and the environment steps.
    """
    queue = list(enumerate(episodes))[::-1]
    finals: list[dict[str, Any]] = [{} for _ in episodes]
    first = [queue.pop() for _ in range(min(venv.num_envs, len(queue)))]
    obs, infos = venv.begin([e for _, e in first])
    owner = [k for k, _ in first]  # which episode each slot runs
    current_obs, current_info = list(obs), list(infos)
    for slot in range(len(first)):
        start(slot, current_obs[slot], current_info[slot])
    running, steps = list(range(len(first))), 0
    while running:
        actions, _ = decide(running, [current_obs[i] for i in running], [current_info[i] for i in running])
        results = venv.advance(running, actions)
        steps += len(running)
        still = []
        for slot, (o, _, term, trunc, info) in zip(running, results, strict=True):
            current_obs[slot], current_info[slot] = o, info
            if not (term or trunc):
                still.append(slot)
                continue
            finals[owner[slot]] = info
            if finish is not None:
                finish(slot, info)
            if queue:
                k, (episode, seed) = queue.pop()
                owner[slot] = k
                current_obs[slot], current_info[slot] = venv.restart(slot, episode, seed)
                start(slot, current_obs[slot], current_info[slot])
                still.append(slot)
        running = still
    return finals, steps
