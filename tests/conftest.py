"""Shared fixtures: the real-data folder (skip cleanly when absent) and small graphs."""

from __future__ import annotations

from pathlib import Path

import pytest

from kgnav.paths import REPO_ROOT, data_root


def _data(sub: str) -> Path:
    path = data_root() / sub
    if not path.exists():
        pytest.skip(f"real data not found at {path}; set KGNAV_DATA to the folder holding {sub}")
    return path


@pytest.fixture(scope="session")
def mp3d_dir() -> Path:
    """../shared/data/mp3d_connectivity (or $KGNAV_DATA/mp3d_connectivity)."""
    return _data("mp3d_connectivity")


@pytest.fixture(scope="session")
def vln_dir() -> Path:
    """../shared/data/vln_annotations."""
    return _data("vln_annotations")


@pytest.fixture(scope="session")
def knowledge_data_dir() -> Path:
    """../shared/data/knowledge."""
    return _data("knowledge")


@pytest.fixture(scope="session")
def scans(mp3d_dir: Path):  # type: ignore[no-untyped-def]
    from kgnav.graph import MatterportScans

    return MatterportScans(mp3d_dir)


@pytest.fixture(scope="session")
def toy_dir() -> Path:
    """The small synthetic house shipped with the examples."""
    return REPO_ROOT / "examples" / "data"
