"""B episodes in lock-step behind Gymnasium's vector API, for batched rollouts and training.

:class:`NavVectorEnv` steps ``B`` copies of one kgnav environment (they share its task set and per-scene
tables) and returns batched observations: every array of the single observation stacked into a padded
``(B, ...)`` array — pads are ``-1`` and the masks (``action_mask``, ``visited``, ``frontier``) come with
them, ready for padded dense tensors — and ``instruction`` as a tuple of strings. ``infos`` follow
Gymnasium's vector convention (each key with its ``_key`` mask); :attr:`NavVectorEnv.infos` keeps the
same per-episode dictionaries unbatched, which is what agents read (``info["task"]``, ``info["teacher"]``).

Autoreset is Gymnasium's ``SAME_STEP`` mode: when episode ``i`` ends, its final observation and info go to
``infos["final_obs"][i]`` / ``infos["final_info"]`` and the sub-environment starts the next episode of the
schedule in the same step. The schedule is a sequence of ``(episode, seed)`` pairs consumed in order by
whichever sub-environment needs one (the first ``B`` at :meth:`reset`); sub-environment ``i`` given
``(e, s)`` is reset exactly as a single environment with ``reset(seed=s, options={"episode": e})``, so the
lock-step run produces the trajectories of ``B`` single environments with the same seeds (tested bit for
bit). Without a schedule, episodes come from each sub-environment's seeded generator.

Examples:
    >>> venv = NavVectorEnv.make("house", 4, env_kwargs={"episodes": 8}, schedule=[(i, i) for i in range(8)])
    >>> obs, infos = venv.reset()
    >>> obs["action_mask"].shape[0], len(obs["instruction"]), [i["task"].episode_id for i in venv.infos][:1]
    (4, 4, ['house0-0-0_0'])
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from kgnav.errors import ConfigError

__all__ = ["NavVectorEnv", "stack_observations"]


def stack_observations(items: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Batch single observations: arrays and numbers stacked along a new first axis, text as a tuple."""
    first = items[0]
    out: dict[str, Any] = {}
    for key, value in first.items():
        if isinstance(value, str):
            out[key] = tuple(o[key] for o in items)
        elif isinstance(value, np.ndarray):
            out[key] = np.stack([o[key] for o in items])
        else:
            out[key] = np.array([o[key] for o in items])
    return out


class NavVectorEnv(VectorEnv[Any, Any, Any]):
    """Lock-step copies of one environment; see the module docstring.

    Args:
        envs: The sub-environments (wrapped as needed); :meth:`make` builds them from a registered name.
        schedule: ``(episode, seed)`` pairs, in the order sub-environments start episodes.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(self, envs: Sequence[gym.Env[Any, Any]], schedule: Iterable[tuple[int, int]] | None = None) -> None:
        if not envs:
            raise ConfigError("envs", [], fix="give at least one environment")
        self.envs = list(envs)
        self.num_envs = len(self.envs)
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._schedule = iter(schedule) if schedule is not None else None
        self.infos: list[dict[str, Any]] = [{} for _ in self.envs]
        self.started: list[tuple[int | None, int | None]] = []  # (episode, seed) each start took, in order
        self._obs: list[dict[str, Any]] = []

    @classmethod
    def make(
        cls,
        name: str,
        num_envs: int,
        *,
        env_kwargs: dict[str, Any] | None = None,
        wrappers: Sequence[str] = (),
        schedule: Iterable[tuple[int, int]] | None = None,
    ) -> NavVectorEnv:
        """``num_envs`` copies of the registered environment ``name`` (sharing its tasks), each wrapped."""
        from . import make
        from .wrappers import wrap

        if num_envs < 1:
            raise ConfigError("num_envs", num_envs, fix="step at least one environment")
        base = make(name, **(env_kwargs or {}))
        prepare = getattr(base, "prepare_replicas", None)
        if prepare is not None:
            prepare(num_envs)
        copies = [base, *(base.replica() for _ in range(num_envs - 1))]  # type: ignore[attr-defined]
        return cls([wrap(env, wrappers) for env in copies], schedule)

    def set_schedule(self, schedule: Iterable[tuple[int, int]]) -> None:
        """Episodes to start from now on (the ones not yet started of an earlier schedule are dropped)."""
        self._schedule = iter(schedule)

    def _start(self, i: int, seed: int | None = None, episode: int | None = None) -> tuple[Any, dict[str, Any]]:
        if episode is None and seed is None and self._schedule is not None:
            nxt = next(self._schedule, None)
            if nxt is not None:
                episode, seed = nxt
        self.started.append((episode, seed))
        options = {"episode": int(episode)} if episode is not None else None
        return self.envs[i].reset(seed=None if seed is None else int(seed), options=options)

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start every sub-environment.

        ``seed`` is one seed per sub-environment (or a base, ``seed + i``) and ``options={"episodes": [...]}``
        one episode each; without them the schedule decides.
        """
        n = self.num_envs
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = [int(s) for s in seed]
        episodes = list((options or {}).get("episodes", [None] * n))
        if len(seeds) != n or len(episodes) != n:
            raise ConfigError("reset", f"{len(seeds)} seeds, {len(episodes)} episodes", fix=f"give {n} of each")
        infos: dict[str, Any] = {}
        self._obs = []
        for i in range(n):
            obs, info = self._start(i, seeds[i], episodes[i])
            self._obs.append(obs)
            self.infos[i] = info
            infos = self._add_info(infos, info, i)
        return stack_observations(self._obs), infos

    def step(
        self, actions: NDArray[np.int64] | Sequence[int]
    ) -> tuple[dict[str, Any], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step every sub-environment; an ended episode is replaced by the next one in the same step."""
        n = self.num_envs
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        infos: dict[str, Any] = {}
        for i, env in enumerate(self.envs):
            obs, reward, term, trunc, info = env.step(actions[i])
            rewards[i], terminated[i], truncated[i] = float(reward), term, trunc
            if term or trunc:
                infos = self._add_info(infos, {"final_obs": obs, "final_info": info}, i)
                final_obs, final_info = obs, info
                obs, info = self._start(i)
                info = {**info, "final_info": final_info, "final_obs": final_obs}
            self._obs[i] = obs
            self.infos[i] = info
            infos = self._add_info(infos, {k: v for k, v in info.items() if k not in ("final_info", "final_obs")}, i)
        return stack_observations(self._obs), rewards, terminated, truncated, infos

    # ------------------------------------------------------------------ episode batches (no autoreset)
    def begin(self, episodes: Sequence[tuple[int, int]]) -> tuple[list[Any], list[dict[str, Any]]]:
        """Start ``(episode, seed)`` in sub-environments ``0..len(episodes)-1``; their observations and infos.

        With :meth:`advance`, a fixed batch of episodes runs to its ends in lock-step (no autoreset): what a
        training update that learns from whole episodes needs.
        """
        if not 0 < len(episodes) <= self.num_envs:
            raise ConfigError("episodes", len(episodes), fix=f"start 1..{self.num_envs} episodes at once")
        self._obs = [None] * self.num_envs  # type: ignore[list-item]
        for i, (episode, seed) in enumerate(episodes):
            self._obs[i], self.infos[i] = self._start(i, seed, episode)
        n = len(episodes)
        return self._obs[:n], self.infos[:n]

    def restart(self, slot: int, episode: int, seed: int) -> tuple[Any, dict[str, Any]]:
        """Start ``(episode, seed)`` in sub-environment ``slot`` (one whose episode ended)."""
        self._obs[slot], self.infos[slot] = self._start(slot, seed, episode)
        return self._obs[slot], self.infos[slot]

    def set_policy_probs(self, slots: Sequence[int], probs: NDArray[np.floating]) -> None:
        """Give the agent's distribution over actions to the sub-environments that read one (the ask rules).

        ``probs`` is ``(len(slots), A)``; each row is renormalised to sum to 1 in float64.
        """
        for row, slot in enumerate(slots):
            env = self.envs[slot]
            if hasattr(env, "policy_probs"):
                p = np.asarray(probs[row], dtype=np.float64)
                env.policy_probs = p / p.sum()

    def advance(
        self, slots: Sequence[int], actions: Sequence[int]
    ) -> list[tuple[Any, float, bool, bool, dict[str, Any]]]:
        """Step only the sub-environments ``slots`` (running episodes of :meth:`begin`); one 5-tuple each."""
        out = []
        for i, action in zip(slots, actions, strict=True):
            obs, reward, term, trunc, info = self.envs[i].step(action)
            self._obs[i], self.infos[i] = obs, info
            out.append((obs, float(reward), bool(term), bool(trunc), info))
        return out

    def close_extras(self, **kwargs: Any) -> None:
        """Close the sub-environments."""
        for env in self.envs:
            env.close()
