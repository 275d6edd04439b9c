"""One registry that names kgnav's components for the CLI and for configs.

Components register under a kind (``"planner"``, ``"env"``, ``"loader"``, ``"encoder"``, ``"metric"``)
and a name. Registration stores a dotted import path or an object, so naming a component never imports
its heavy dependencies: the CLI can list planners without importing torch.

Examples:
    >>> from kgnav.registry import Registry
    >>> reg = Registry()
    >>> reg.register("loader", "json", "json:loads")
    >>> reg.get("loader", "json")('{"a": 1}')
    {'a': 1}
    >>> reg.names("loader")
    ['json']
"""

from __future__ import annotations

import importlib
from typing import Any

from kgnav.errors import UnknownComponent

__all__ = ["REGISTRY", "Registry", "get", "names", "register"]


class Registry:
    """Maps ``(kind, name)`` to a component or the import path of one."""

    def __init__(self) -> None:
        self._entries: dict[str, dict[str, object]] = {}

    def register(self, kind: str, name: str, target: object) -> None:
        """Register ``target`` (an object, or ``"module:attribute"``) as ``name`` of ``kind``.

        Raises:
            ValueError: If the name is already taken by a different target.
        """
        table = self._entries.setdefault(kind, {})
        if name in table and table[name] != target:
            raise ValueError(f"{kind} {name!r} is already registered as {table[name]!r}")
        table[name] = target

    def names(self, kind: str) -> list[str]:
        """Sorted names registered under ``kind``."""
        return sorted(self._entries.get(kind, {}))

    def kinds(self) -> list[str]:
        """Sorted kinds that have at least one component."""
        return sorted(self._entries)

    def get(self, kind: str, name: str) -> Any:
        """The component registered as ``name``, importing it on first use.

        Raises:
            UnknownComponent: If nothing is registered under that name; the message lists valid names.
        """
        table = self._entries.get(kind, {})
        if name not in table:
            raise UnknownComponent(kind, name, table)
        target = table[name]
        if isinstance(target, str) and ":" in target:
            module, _, attribute = target.partition(":")
            target = getattr(importlib.import_module(module), attribute)
            table[name] = target
        return target


REGISTRY = Registry()
register = REGISTRY.register
get = REGISTRY.get
names = REGISTRY.names

# Built-in components, named by import path so that looking them up stays cheap.
for _name, _path in {
    "mp3d": "kgnav.graph.mp3d:load_connectivity",
    "mp3d-dir": "kgnav.graph.mp3d:MatterportScans",
    "networkx": "kgnav.graph.convert:from_networkx",
    # knowledge formats (the names `kgnav kg load --format` takes); each reads into a GraphBuilder
    "conceptnet": "kgnav.knowledge.loaders:read_conceptnet",
    "jsonld": "kgnav.knowledge.loaders:read_conceptnet_jsonld",
    "vg": "kgnav.knowledge.loaders:read_vg_relations",
    "vg-sgg": "kgnav.knowledge.vg:load_sgg_dicts",
    "rdf": "kgnav.knowledge.rdf:read_rdf",
    "csv": "kgnav.knowledge.loaders:read_table",
    "triples": "kgnav.knowledge.loaders:read_triple_lines",
    "store": "kgnav.knowledge.persist:open_store",
}.items():
    register("loader", _name, _path)

# Planners (the names `kgnav run --planner` takes), registered here so that listing them imports nothing.
for _name, _path in {
    "random": "kgnav.planners.random:RandomPlanner",
    "oracle": "kgnav.planners.oracle:OraclePlanner",
    "frontier": "kgnav.planners.frontier:FrontierPlanner",
    "knowledge": "kgnav.planners.knowledge:KnowledgePlanner",
    "azhp": "kgnav.planners.azhp:AZHPPlanner",
}.items():
    register("planner", _name, _path)

# Environments (the names `kgnav run --env` takes; `gymnasium.make("kgnav/House-v0")` works too).
for _name, _path in {
    "r2r": "kgnav.envs:make_r2r",
    "reverie": "kgnav.envs:make_reverie",
    "house": "kgnav.envs:make_house",
    "asknav": "kgnav.envs:make_asknav",
    "grid": "kgnav.envs:make_grid",
}.items():
    register("env", _name, _path)

# Environment wrappers (the names `kgnav run --wrapper` takes).
for _name, _path in {
    "teacher": "kgnav.envs.wrappers:TeacherSignals",
    "assistant": "kgnav.envs.assistant:AskForHelp",
}.items():
    register("wrapper", _name, _path)
