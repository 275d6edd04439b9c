"""Each system's README names its parts by their modules and objects: every name must resolve."""

from __future__ import annotations

import importlib
import re

import pytest

from kgnav.paths import REPO_ROOT
from kgnav.registry import names

NAME = re.compile(r"`(kgnav(?:\.\w+)+)`")
LISTED = re.compile(r"`(kgnav(?:\.\w+)+)\.(\w+)`((?:, `\w+`)*)")


def _resolve(dotted: str) -> object:
    """A module, or an attribute of the longest importable module prefix."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


@pytest.mark.parametrize("name", names("system"))
def test_every_name_in_a_system_readme_exists(name: str) -> None:
    text = (REPO_ROOT / "kgnav" / "systems" / name / "README.md").read_text()
    for dotted in NAME.findall(text):
        if dotted.endswith("_"):
            continue
        _resolve(dotted)
    for module, first, rest in LISTED.findall(text):  # `kgnav.m.A`, `B`, `C`: B and C live beside A
        owner = _resolve(f"{module}.{first}")
        home = importlib.import_module(getattr(owner, "__module__", module))
        for other in re.findall(r"`(\w+)`", rest):
            assert hasattr(home, other) or hasattr(_resolve(module), other), f"{module}: no {other}"
    assert f"kgnav train {name}" in text


@pytest.mark.parametrize("name", names("system"))
def test_a_system_is_one_folder_with_the_same_roles(name: str) -> None:
    """config, model, learner, evaluate, probe and a README in every system's folder; an agent where it plans.

    The registry finds the system (``SYSTEM``) and its planner (``agent.PLANNER``) by the folder's name.
    """
    from kgnav.registry import get

    folder = REPO_ROOT / "kgnav" / "systems" / name
    files = {p.name for p in folder.iterdir()}
    assert {"__init__.py", "config.py", "model.py", "learner.py", "evaluate.py", "probe.py", "README.md"} <= files
    system = get("system", name)
    assert system.package == f"kgnav.systems.{name}" and callable(
        importlib.import_module(system.package + ".learner").train
    )
    if system.planner is None:
        assert "agent.py" not in files
    else:
        assert system.planner == name and "agent.py" in files
        assert get("planner", name) is importlib.import_module(f"{system.package}.agent").PLANNER
