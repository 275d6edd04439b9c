"""Data flows one way: every module imports only from its own package or from layers below it.

The layer order is kgnav's architecture (README, "Layers"); a lazy import inside a function counts as
much as one at the top of a file. Module-level import cycles between packages are checked too.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

from kgnav.paths import REPO_ROOT

LAYERS: list[set[str]] = [
    {"errors", "paths"},
    {"registry", "contract", "jsonio", "runs", "goals", "cluster"},
    {"metrics"},
    {"text", "graph", "knowledge"},
    {"datasets"},
    {"envs", "nn"},
    {"planners"},
    {"train"},
    {"eval"},
    {"systems"},
    {"serve"},
    {"cli"},
]
LEVEL = {package: k for k, layer in enumerate(LAYERS) for package in layer}
ROOT = REPO_ROOT / "kgnav"


def _module(path: Path) -> str:
    parts = list(path.relative_to(REPO_ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, module: str) -> list[tuple[str, bool]]:
    """(imported kgnav module, at module level) for every import in a file."""
    tree = ast.parse(path.read_text())
    top_level = {id(node) for node in tree.body}
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            names = [".".join(base + ([node.module] if node.module else []))]
            if node.module is None or node.module == "kgnav":  # from . import x / from kgnav import metrics
                names = [".".join([*(base or ["kgnav"]), a.name]) for a in node.names]
        else:
            continue
        out += [(n, id(node) in top_level) for n in names if n.startswith("kgnav")]
    return out


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _graph() -> dict[str, list[tuple[str, bool]]]:
    return {_module(p): _imports(p, _module(p)) for p in ROOT.rglob("*.py")}


def test_every_package_has_a_layer() -> None:
    packages = {_package(m) for m in _graph()} - {""}
    assert packages <= set(LEVEL), f"put {sorted(packages - set(LEVEL))} in a layer"


def test_no_upward_import() -> None:
    upward = []
    for module, imports in _graph().items():
        mine = _package(module)
        if not mine:
            continue
        for target, _ in imports:
            theirs = _package(target)
            if theirs and theirs != mine and theirs in LEVEL and LEVEL[theirs] >= LEVEL[mine]:
                upward.append(f"{module} imports {target}")
    assert not upward, "\n".join(upward)


def test_no_import_cycle_between_packages() -> None:
    edges: dict[str, set[str]] = defaultdict(set)
    for module, imports in _graph().items():
        for target, _ in imports:
            a, b = _package(module), _package(target)
            if a and b and a != b:
                edges[a].add(b)
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in edges[node]:
            assert state.get(nxt) != 1, f"import cycle: {' -> '.join([*trail, node, nxt])}"
            if nxt not in state:
                visit(nxt, [*trail, node])
        state[node] = 2

    for node in list(edges):
        if node not in state:
            visit(node, [])


def test_a_system_folder_imports_no_other_system() -> None:
    """Each system is one unit: its folder imports the shared layers and itself, never another system."""
    crossing = []
    for module, imports in _graph().items():
        parts = module.split(".")
        if len(parts) < 3 or parts[1] != "systems":
            continue
        for target, _ in imports:
            theirs = target.split(".")
            if len(theirs) > 2 and theirs[1] == "systems" and theirs[2] != parts[2] and theirs[2] != "common":
                crossing.append(f"{module} imports {target}")
    assert not crossing, "\n".join(crossing)


def test_the_learned_systems_live_in_their_folders() -> None:
    """No system's model, agent or learner is left in the shared packages (issue 39 §1)."""
    for package in ("nn", "planners", "train", "eval"):
        names = {p.stem for p in (ROOT / package).glob("*.py")}
        left = {n for n in names for s in ("azhp", "akcr", "hspnav", "sfodnav", "smcn", "successor") if s in n}
        assert not left, f"kgnav/{package}/ still holds {sorted(left)}"
