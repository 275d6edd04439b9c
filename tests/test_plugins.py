"""Third-party packages add components through the ``kgnav.plugins`` entry-point group.

A tiny plugin package is installed into the test environment (pip, offline, no build isolation) and its
planner runs through ``kgnav run``; it is uninstalled afterwards.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

PYPROJECT = """
[build-system]
requires = ["setuptools"]
build-backend = "setuptools.build_meta"

[project]
name = "kgnav-plugin-firststep"
version = "0.0.1"

[project.entry-points."kgnav.plugins"]
firststep = "kgnav_firststep:register"

[tool.setuptools]
py-modules = ["kgnav_firststep"]
"""

MODULE = '''
"""A plugin planner: always the first listed neighbour, stop after three steps."""

from kgnav.planners.base import Planner


class FirstStep(Planner):
    name = "firststep"

    def act(self, observation, info):
        if int(observation["step"]) >= 3:
            return self.task.stop_action
        return int(observation["neighbours"][0])


def register(registry):
    registry.register("planner", "firststep", "kgnav_firststep:FirstStep")
'''


def _pip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pip", "-q", *args], capture_output=True, text=True, timeout=300)


@pytest.fixture
def plugin(tmp_path: Path):  # type: ignore[no-untyped-def]
    src = tmp_path / "plugin"
    src.mkdir()
    (src / "pyproject.toml").write_text(PYPROJECT)
    (src / "kgnav_firststep.py").write_text(textwrap.dedent(MODULE))
    done = _pip("install", "--no-deps", "--no-build-isolation", "--no-index", str(src))
    if done.returncode != 0:
        pytest.fail(f"installing the plugin failed: {done.stderr[-2000:]}")
    yield
    _pip("uninstall", "-y", "kgnav-plugin-firststep")


def test_a_plugin_planner_runs_through_kgnav_run(plugin: None, tmp_path: Path) -> None:
    out = tmp_path / "preds.json"
    cmd = [
        sys.executable,
        "-m",
        "kgnav.cli",
        "run",
        "--env",
        "house",
        "--planner",
        "firststep",
        "--episodes",
        "3",
        "--out",
        str(out),
        "--quiet",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "firststep" in done.stdout and "3 episodes" in done.stdout
    listed = subprocess.run(
        [sys.executable, "-c", "from kgnav.registry import names; print(names('planner'))"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "firststep" in listed.stdout


def test_a_broken_plugin_warns_and_kgnav_still_works(monkeypatch: pytest.MonkeyPatch) -> None:
    from kgnav.registry import Registry

    class Point:
        name, value = "broken", "nowhere:register"

        def load(self):  # type: ignore[no-untyped-def]
            raise ImportError("no module named nowhere")

    reg = Registry()
    import importlib.metadata as md

    monkeypatch.setattr(md, "entry_points", lambda group: [Point()] if group == "kgnav.plugins" else [])
    with pytest.warns(UserWarning, match="plugin 'broken'"):
        assert reg.load_plugins() == []
