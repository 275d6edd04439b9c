"""Environments shared by the environment tests (built once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from kgnav.envs import GraphNavEnv, make


@pytest.fixture(scope="session")
def house_env() -> GraphNavEnv:
    env = make("house", seed=0, episodes=20, per_house=5)
    assert isinstance(env, GraphNavEnv)
    return env


@pytest.fixture(scope="session")
def reverie_env(mp3d_dir: Path, vln_dir: Path) -> GraphNavEnv:
    env = make("reverie", split="val_seen", connectivity=mp3d_dir)
    assert isinstance(env, GraphNavEnv)
    return env


@pytest.fixture(scope="session")
def r2r_env(mp3d_dir: Path, vln_dir: Path) -> GraphNavEnv:
    env = make("r2r", split="val_seen", connectivity=mp3d_dir)
    assert isinstance(env, GraphNavEnv)
    return env
