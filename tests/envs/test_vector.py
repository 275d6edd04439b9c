"""The vector environment: B episodes in lock-step equal B single environments with the same seeds."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from kgnav.envs import make
from kgnav.envs.vector import NavVectorEnv
from kgnav.envs.wrappers import TeacherSignals
from kgnav.errors import ConfigError
from kgnav.paths import data_root

KWARGS: dict[str, dict[str, Any]] = {
    "house": {"seed": 4, "episodes": 24, "per_house": 4},
    "asknav": {"seed": 4, "episodes": 24, "per_house": 4},
    "grid": {"episodes": 24, "max_steps": 12},
    "reverie": {"split": "val_seen"},
}


def _policy(obs: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
    """A random valid action per episode (masked where the env has a mask)."""
    if "action_mask" not in obs:
        return rng.integers(4, size=len(obs["image"]))
    return np.array([rng.choice(np.flatnonzero(m)) for m in obs["action_mask"]])


@pytest.mark.parametrize("name", sorted(KWARGS))
def test_lock_step_equals_single_envs(name: str) -> None:
    if name == "reverie" and not (data_root() / "vln_annotations").is_dir():
        pytest.skip(f"REVERIE data not found under {data_root()}; set KGNAV_DATA")
    b, steps = 4, 40
    schedule = [((7 * k) % 24, 100 + k) for k in range(400)]
    venv = NavVectorEnv.make(name, b, env_kwargs=KWARGS[name], wrappers=("teacher",), schedule=schedule)
    obs, _ = venv.reset()
    rng = np.random.default_rng(0)
    per_env: list[list[tuple[Any, ...]]] = [[] for _ in range(b)]  # (obs, action, reward, done, info) per env
    resets: dict[int, list[tuple[int | None, int | None]]] = {i: [venv.started[i]] for i in range(b)}
    for _ in range(steps):
        actions = _policy(obs, rng)
        before = [{k: v[i] for k, v in obs.items()} for i in range(b)]
        started = len(venv.started)
        obs, rewards, terminated, truncated, _ = venv.step(actions)
        ended = [i for i in range(b) if terminated[i] or truncated[i]]
        for i, start in zip(ended, venv.started[started:], strict=True):  # restarts go in env order
            resets[i].append(start)
        for i in range(b):
            done = bool(terminated[i] or truncated[i])
            final = venv.infos[i]["final_info"] if done else venv.infos[i]
            per_env[i].append((before[i], int(actions[i]), float(rewards[i]), done, final))
    single_env = TeacherSignals(make(name, **KWARGS[name]))
    compared = 0
    for i in range(b):
        queue = iter(resets[i])
        episode, seed = next(queue)
        o, info = single_env.reset(seed=seed, options={"episode": episode})
        for before, action, reward, done, final in per_env[i]:
            _same(o, before)
            o, r, te, tr, info = single_env.step(action)
            assert r == reward and (te or tr) == done
            assert info.get("episode") == final.get("episode")
            compared += 1
            if done:
                episode, seed = next(queue)
                o, info = single_env.reset(seed=seed, options={"episode": episode})
    assert compared == b * steps
    assert sum(len(v) for v in resets.values()) > b  # some episodes ended and restarted in lock-step


def _same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert a[k].dtype == np.asarray(b[k]).dtype and np.array_equal(a[k], b[k]), k
        else:
            assert a[k] == b[k], k


def test_batched_observations_are_padded_arrays_with_masks() -> None:
    venv = NavVectorEnv.make("house", 3, env_kwargs=KWARGS["house"], schedule=[(i, i) for i in range(24)])
    obs, infos = venv.reset()
    assert obs["neighbours"].shape[0] == 3 and obs["neighbours"].dtype == np.int64
    assert obs["action_mask"].shape == (3, venv.single_action_space.n)
    assert isinstance(obs["instruction"], tuple) and len(obs["instruction"]) == 3
    assert infos["_task"].all() and [i["task"].episode_id for i in venv.infos] == [t.episode_id for t in infos["task"]]
    assert venv.observation_space["neighbours"].shape[0] == 3


def test_explicit_reset_seeds_and_episodes() -> None:
    venv = NavVectorEnv.make("house", 2, env_kwargs=KWARGS["house"])
    venv.reset(seed=[5, 6], options={"episodes": [2, 3]})
    assert venv.started == [(2, 5), (3, 6)]
    with pytest.raises(ConfigError, match="give 2"):
        venv.reset(seed=[1, 2, 3])
