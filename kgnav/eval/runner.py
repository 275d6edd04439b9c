"""Rollouts of a planner on an environment: in-process, across processes, or on a Ray cluster.

Episode ``i`` always runs with ``env.reset(seed=seed + i, options={"episode": i})`` and a planner seeded
with ``seed + i``, in a fresh copy of the environment per worker, so the records are the same
whichever way the episodes are spread (tested). Results come back in episode order.

Examples:
    >>> spec = RunSpec("house", "oracle", env_kwargs={"episodes": 4}, seed=0)
    >>> result = run(spec)
    >>> result.summary["sr"], len(result.predictions)
    (1.0, 4)
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from kgnav.errors import ConfigError, EmptyRun

Record = dict[str, Any]


@dataclass(frozen=True)
class RunSpec:
    """What to run: an environment and a planner by registry name, with their arguments.

    Attributes:
        env: Environment name (``r2r``, ``reverie``, ``house``, ``asknav``, ``grid``).
        planner: Planner name (``random``, ``oracle``, ``frontier``, ``knowledge``, ``azhp``).
        env_kwargs: Arguments of the environment factory.
        planner_kwargs: Arguments of the planner.
        seed: Base seed; episode ``i`` uses ``seed + i``.
        wrappers: Registered wrappers around the environment, innermost first (``teacher``, ``assistant``);
            the wrappers a planner needs (the oracle: ``teacher``) are added innermost when missing.
        lockstep: Episodes each process steps in lock-step (``1``: one after another). Above 1 the planner
            must be a :class:`~kgnav.contract.SlotAgent` (AZHP is): it decides for all running episodes at
            once, in one batched forward, on a :class:`~kgnav.envs.vector.NavVectorEnv`; each episode
            still resets with its own seed, so the trajectories are those of the one-at-a-time run up to
            float rounding (a batch's sums round differently from one episode's).
    """

    env: str
    planner: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    planner_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    wrappers: tuple[str, ...] = ()
    lockstep: int = 1

    def __post_init__(self) -> None:
        if self.lockstep < 1:
            raise ConfigError("lockstep", self.lockstep, fix="1 (one episode at a time) or more episodes at once")


@dataclass
class RunResult:
    """Per-episode records, predictions in ``kgnav eval``'s format, and the means.

    Attributes:
        records: One row per episode: index, instr_id, scan, target, the metrics, steps, hops.
        predictions: ``{"instr_id", "trajectory", "pred_objid"?}`` per episode.
        summary: Mean of each metric over episodes.
    """

    records: pd.DataFrame
    predictions: list[Record]
    summary: dict[str, float]

    def write_predictions(self, path: str | Path) -> Path:
        """Write the predictions as JSON (``kgnav eval --predictions`` reads it)."""
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(self.predictions))
        return out


_ENV_CACHE: dict[str, Any] = {}


def wrappers(spec: RunSpec) -> tuple[str, ...]:
    """The wrappers a run applies: those the planner needs (innermost), then the spec's."""
    from kgnav.registry import get

    needs = getattr(get("planner", spec.planner), "needs", None)
    extra = ("teacher",) if needs is not None and needs.teacher and "teacher" not in spec.wrappers else ()
    return extra + tuple(spec.wrappers)


def environment(spec: RunSpec) -> Any:
    """A worker's environment for ``spec``, inside fresh wrappers (the environment is built once per process)."""
    from kgnav.envs import make
    from kgnav.envs.wrappers import wrap

    key = json.dumps([spec.env, spec.env_kwargs], sort_keys=True, default=str)
    if key not in _ENV_CACHE:
        _ENV_CACHE.clear()
        _ENV_CACHE[key] = make(spec.env, **spec.env_kwargs)
    return wrap(_ENV_CACHE[key], wrappers(spec))


def score(spec: RunSpec, result: RunResult) -> Any:
    """Score a run's predictions with :func:`kgnav.eval.scoring.evaluate` (the code behind ``kgnav eval``)."""
    from kgnav.datasets.vln import parse_predictions
    from kgnav.eval.scoring import evaluate

    tasks = environment(spec).unwrapped.tasks
    indices = [int(i) for i in result.records["episode"]]
    episodes = [tasks.get(i)[1].episode for i in indices]
    return evaluate(tasks.graphs(indices), episodes, parse_predictions(result.predictions))


def rollout(env: Any, planner: Any, episode: int, seed: int = 0) -> dict[str, Any]:
    """Run one episode to its end; returns the last ``info`` (its ``episode`` is the :class:`EpisodeRecord`).

    The environment is reset with ``seed + episode`` and the planner seeded the same way, with the task
    description the environment put in ``info["task"]``.
    """
    obs, info = env.reset(seed=seed + episode, options={"episode": episode})
    planner.reset(info["task"], obs, info, seed=seed + episode)
    helper = _assistant(env)
    done = False
    while not done:
        action = planner.act(obs, info)
        if helper is not None:  # the ask rules read the agent's distribution where it has one
            helper.policy_probs = getattr(planner, "action_probs", None)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    out: dict[str, Any] = info
    return out


def _assistant(env: Any) -> Any:
    """The :class:`~kgnav.envs.assistant.AskForHelp` wrapper around ``env``, if any."""
    from kgnav.envs.assistant import AskForHelp

    while env is not None:
        if isinstance(env, AskForHelp):
            return env
        env = getattr(env, "env", None)
    return None


def _record(episode: int, last: dict[str, Any], diagnostics: dict[str, float] | None) -> Record:
    """One episode's row: its metrics from the final ``info``'s record, diagnostics and asks."""
    from kgnav.metrics import episode_metrics

    record = last["episode"]
    extra = {f"diag_{k}": v for k, v in (diagnostics or {}).items()}
    if "ask_counts" in last:  # the assistant's requests this episode, in total and per rule
        extra |= {"asks": last["asks"], **{f"ask_{rule}": n for rule, n in last["ask_counts"].items()}}
    return {
        "episode": episode,
        "instr_id": record.instr_id,
        "scan": record.scan,
        "target": record.target,
        **episode_metrics(record),
        "hops": len(record.nodes) - 1,
        **extra,
    }


def run_episodes(spec: RunSpec, indices: Sequence[int], progress: Any = None) -> tuple[list[Record], list[Record]]:
    """Run episodes ``indices`` in this process; returns (records, predictions) in that order."""
    from kgnav.planners import make_planner

    planner = make_planner(spec.planner, **spec.planner_kwargs)
    if spec.lockstep > 1:
        return _run_lockstep(spec, planner, indices, progress)
    env = environment(spec)
    records, predictions = [], []
    for i in indices:
        last = rollout(env, planner, i, spec.seed)
        report = getattr(planner, "diagnostics", None)  # a planner may report per-episode diagnostics
        records.append(_record(i, last, report() if callable(report) else None))
        predictions.append(last["episode"].prediction())
        if progress is not None:
            progress.update(1)
    return records, predictions


def _run_lockstep(
    spec: RunSpec, planner: Any, indices: Sequence[int], progress: Any
) -> tuple[list[Record], list[Record]]:
    """``spec.lockstep`` episodes at a time through a vector env, one :meth:`act_slots` per step."""
    from kgnav.contract import SlotAgent
    from kgnav.envs.vector import NavVectorEnv

    if not isinstance(planner, SlotAgent):
        raise ConfigError(
            "lockstep",
            spec.lockstep,
            fix=f"planner {spec.planner!r} decides one episode at a time: run it with lockstep 1 "
            "(drop --lockstep); slot agents (akcr, azhp, hspnav) take more",
        )
    if not indices:
        return [], []
    episodes = [(int(i), spec.seed + int(i)) for i in indices]
    venv = NavVectorEnv.make(
        spec.env, min(spec.lockstep, len(episodes)), env_kwargs=spec.env_kwargs, wrappers=wrappers(spec)
    )
    try:
        finals, diagnostics, _ = stream_slot_agent(planner, venv, episodes, progress)
    finally:
        venv.close()
    records = [_record(e, last, diagnostics.get(e)) for (e, _), last in zip(episodes, finals, strict=True)]
    return records, [last["episode"].prediction() for last in finals]


def stream_slot_agent(
    planner: Any, venv: Any, episodes: Sequence[tuple[int, int]], progress: Any = None
) -> tuple[list[dict[str, Any]], dict[int, dict[str, float]], int]:
    """Run ``(episode, seed)`` pairs with a :class:`~kgnav.contract.SlotAgent` on ``venv``'s slots, kept busy.

    An agent with ``slot_action_probs`` (its last :meth:`act_slots`' distributions, in the env's layout)
    hands them to the assistant's ask rules, as :func:`rollout` does with ``action_probs``. Returns each
    episode's final ``info`` (in the order of ``episodes``), each episode's
    ``slot_diagnostics`` where the agent has them, and the environment steps.
    """
    from kgnav.envs.rollout import stream_episodes

    order = iter(episodes)  # stream_episodes starts them in this order
    running: dict[int, int] = {}  # slot -> episode
    diagnostics: dict[int, dict[str, float]] = {}
    report = getattr(planner, "slot_diagnostics", None)

    def start(slot: int, obs: Any, info: dict[str, Any]) -> None:
        episode, seed = next(order)
        running[slot] = episode
        planner.reset_slot(slot, info["task"], obs, info, seed=seed)

    def decide(slots: list[int], obs: list[Any], infos: list[dict[str, Any]]) -> tuple[list[int], None]:
        actions = planner.act_slots(slots, obs, infos)
        probs = getattr(planner, "slot_action_probs", None)
        if probs:  # the ask rules read the agent's distribution where it has one (as rollout's action_probs)
            venv.set_policy_probs(slots, np.stack(probs))
        return actions, None

    def finish(slot: int, info: dict[str, Any]) -> None:
        if callable(report):
            diagnostics[running[slot]] = report(slot)
        if progress is not None:
            progress.update(1)

    finals, steps = stream_episodes(venv, episodes, start, decide, finish)
    return finals, diagnostics, steps


def _chunks(indices: Sequence[int], parts: int) -> list[list[int]]:
    size = max(1, math.ceil(len(indices) / parts))
    return [list(indices[k : k + size]) for k in range(0, len(indices), size)]


def _run_chunk(spec: RunSpec, chunk: list[int]) -> tuple[list[Record], list[Record]]:
    return run_episodes(spec, chunk)


def run(
    spec: RunSpec,
    episodes: int | Sequence[int] | None = None,
    workers: int = 1,
    ray: bool | str = False,
    quiet: bool = True,
) -> RunResult:
    """Run a planner over episodes and collect records, predictions and means.

    Args:
        spec: Environment and planner.
        episodes: How many (the first N), which indices, or all of the environment's when omitted.
        workers: Processes (``1``: in this process). They are forked, except once torch is imported here:
            then they start fresh (``spawn``), so a script calling this needs the usual
            ``if __name__ == "__main__":`` guard.
        ray: ``True`` for a local Ray cluster, or a cluster address (``"ray://host:10001"``, ``"auto"``).
        quiet: No progress bar.
    """
    if workers < 1:
        raise ConfigError("workers", workers, fix="use 1 or more workers")
    env = environment(spec)
    total = int(env.unwrapped.num_episodes)
    if episodes is None:
        indices = list(range(total))
    elif isinstance(episodes, int):
        if episodes < 1:
            raise ConfigError("episodes", episodes, fix="run at least one episode")
        indices = list(range(min(episodes, total)))
    else:
        indices = [int(i) for i in episodes]
    if ray:
        parts = _run_ray(spec, indices, workers, ray, quiet)
    elif workers > 1:
        parts = _run_processes(spec, indices, workers, quiet)
    else:
        with tqdm(total=len(indices), disable=quiet, desc=f"{spec.planner} on {spec.env}", unit="ep") as bar:
            parts = [run_episodes(spec, indices, bar)]
    records = [r for recs, _ in parts for r in recs]
    if not records:
        raise EmptyRun(spec.env, fix=f"it has {total} episodes; ask for at least one (episodes=N, --episodes N)")
    predictions = [p for _, preds in parts for p in preds]
    frame = pd.DataFrame.from_records(records)
    metrics = [c for c in frame.columns if c not in ("episode", "instr_id", "scan", "target")]
    summary = {c: float(frame[c].mean()) for c in metrics} if len(frame) else {}
    return RunResult(frame, predictions, summary)


def _run_processes(
    spec: RunSpec, indices: list[int], workers: int, quiet: bool
) -> list[tuple[list[Record], list[Record]]]:
    # fork is fast, but not once torch has started its thread pools here: a forked child that uses them
    # (loading a checkpoint does) waits forever on locks no thread holds; start clean processes then
    forkable = "fork" in mp.get_all_start_methods() and os.name == "posix" and "torch" not in sys.modules
    method = "fork" if forkable else "spawn"
    chunks = _chunks(indices, workers if spec.lockstep > 1 else workers * 4)  # lock-step: one long stream each
    with ProcessPoolExecutor(workers, mp_context=mp.get_context(method)) as pool:
        futures = [pool.submit(_run_chunk, spec, c) for c in chunks]
        return [f.result() for f in tqdm(futures, disable=quiet, desc=f"{spec.planner} x{workers}", unit="chunk")]


def _run_ray(
    spec: RunSpec, indices: list[int], workers: int, address: bool | str, quiet: bool
) -> list[tuple[list[Record], list[Record]]]:
    from kgnav.cluster import connect_ray

    ray = connect_ray(address, workers)
    remote = ray.remote(_run_chunk)
    chunks = _chunks(indices, max(workers, 1) * 4)
    refs = [remote.remote(spec, c) for c in chunks]
    out: list[tuple[list[Record], list[Record]]] = []
    for ref in tqdm(refs, disable=quiet, desc=f"{spec.planner} on ray", unit="chunk"):
        out.append(ray.get(ref))
    return out
