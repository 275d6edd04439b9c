"""Invariants of every registered environment: Gymnasium's checker, seeding, determinism."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from kgnav.envs import GYM_IDS, make
from kgnav.paths import data_root
from kgnav.registry import names

SMALL = {
    "house": {"episodes": 6, "per_house": 3},
    "asknav": {"episodes": 6, "per_house": 3},
    "grid": {},
    "objectnav": {"episodes": 6, "per_house": 3, "max_steps": 40},
}


def _kwargs(name: str) -> dict[str, Any]:
    if name in ("r2r", "reverie"):
        root = data_root()
        if not (root / "mp3d_connectivity").is_dir() or not (root / "vln_annotations").is_dir():
            pytest.skip(f"real data not found under {root}; set KGNAV_DATA to run the {name} env")
        return {}
    return SMALL[name]


@pytest.mark.parametrize("name", names("env"))
def test_check_env(name: str) -> None:
    env = make(name, **_kwargs(name))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker warns that a directly built env has no spec
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("name", names("env"))
def test_gymnasium_make(name: str) -> None:
    env = gym.make(GYM_IDS[name], **_kwargs(name))
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)


def _trace(env: gym.Env[Any, Any], seed: int, steps: int = 12) -> list[Any]:
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out: list[Any] = [obs, info]
    for _ in range(steps):
        mask = obs.get("action_mask") if isinstance(obs, dict) else None
        action = env.action_space.sample(mask=mask) if mask is not None else env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        out += [obs, reward, info]
        if terminated or truncated:
            break
    return out


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return bool(np.array_equal(a, b))
    return bool(a == b)


@pytest.mark.parametrize("name", names("env"))
def test_same_seed_same_episode(name: str) -> None:
    kwargs = _kwargs(name)
    first, second = _trace(make(name, **kwargs), seed=11), _trace(make(name, **kwargs), seed=11)
    assert _same(first, second)
    other = _trace(make(name, **kwargs), seed=12)
    assert not _same(first[:2], other[:2])  # another seed, another episode
