"""One registry that names kgnav's components for the CLI and for configs.

Components register under a kind (``"planner"``, ``"env"``, ``"wrapper"``, ``"format"``, ``"loader"``,
``"encoder"``) and a name. Registration stores a dotted import path or an object, so naming a component
never imports its heavy dependencies: the CLI can list planners without importing torch.

Third-party packages add components through the entry-point group ``kgnav.plugins``: each entry point
names a function that takes the :class:`Registry` and registers what the package brings. Plugins load on
the first lookup (``names`` or ``get``) of the shared :data:`REGISTRY`; one that fails to load is skipped
with a warning naming it, so a broken plugin never breaks kgnav.

A plugin package declares, in its ``pyproject.toml``::

    [project.entry-points."kgnav.plugins"]
    mypkg = "mypkg.kgnav_plugin:register"

and ``mypkg/kgnav_plugin.py`` holds ``def register(registry): registry.register("planner", "mine",
"mypkg.planner:MyPlanner")``; then ``kgnav run --planner mine`` finds it.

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
import warnings
from pathlib import Path
from typing import Any

from kgnav.errors import UnknownComponent

__all__ = ["PLUGIN_GROUP", "REGISTRY", "Registry", "get", "names", "register"]

PLUGIN_GROUP = "kgnav.plugins"
"""The entry-point group through which installed packages register components."""


class Registry:
    """Maps ``(kind, name)`` to a component or the import path of one."""

    def __init__(self, plugins: bool = False) -> None:
        self._entries: dict[str, dict[str, object]] = {}
        self._plugins_pending = plugins  # load the entry points of PLUGIN_GROUP on the first lookup

    def load_plugins(self) -> list[str]:
        """Run every installed ``kgnav.plugins`` entry point once; returns the names of those that loaded."""
        self._plugins_pending = False
        from importlib.metadata import entry_points

        loaded = []
        for point in entry_points(group=PLUGIN_GROUP):
            try:
                point.load()(self)
            except Exception as err:  # a broken plugin is reported, never fatal
                warnings.warn(f"kgnav plugin {point.name!r} ({point.value}) failed to load: {err}", stacklevel=2)
            else:
                loaded.append(point.name)
        return loaded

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
        if self._plugins_pending:
            self.load_plugins()
        return sorted(self._entries.get(kind, {}))

    def kinds(self) -> list[str]:
        """Sorted kinds that have at least one component."""
        if self._plugins_pending:
            self.load_plugins()
        return sorted(self._entries)

    def get(self, kind: str, name: str) -> Any:
        """The component registered as ``name``, importing it on first use.

        Raises:
            UnknownComponent: If nothing is registered under that name; the message lists valid names.
        """
        if self._plugins_pending:
            self.load_plugins()
        table = self._entries.get(kind, {})
        if name not in table:
            raise UnknownComponent(kind, name, table)
        target = table[name]
        if isinstance(target, str) and ":" in target:
            module, _, attribute = target.partition(":")
            target = getattr(importlib.import_module(module), attribute)
            table[name] = target
        return target


REGISTRY = Registry(plugins=True)
register = REGISTRY.register
get = REGISTRY.get
names = REGISTRY.names


# Built-in components, named by import path so that looking them up stays cheap: the CLI lists planners
# and envs without importing torch or gymnasium.
def _system_folders(agents: bool = False) -> list[str]:
    """The folders of ``kgnav/systems/`` that hold a system (with ``agents``: those with an ``agent.py``).

    A system is one folder: adding one needs no edit here. Its ``__init__.py`` defines ``SYSTEM`` and its
    ``agent.py`` (where it runs as a planner) ``PLANNER``, registered under the folder's name.
    """
    root = Path(__file__).resolve().parent / "systems"
    found = (p for p in root.iterdir() if (p / "__init__.py").is_file() and not p.name.startswith("_"))
    return sorted(p.name for p in found if not agents or (p / "agent.py").is_file())


BUILTINS: dict[str, dict[str, str]] = {
    # graph loaders, and the readers of knowledge files into a GraphBuilder
    "loader": {
        "mp3d": "kgnav.graph.mp3d:load_connectivity",
        "mp3d-dir": "kgnav.graph.mp3d:MatterportScans",
        "networkx": "kgnav.graph.convert:from_networkx",
        "conceptnet": "kgnav.knowledge.loaders:read_conceptnet",
        "jsonld": "kgnav.knowledge.loaders:read_conceptnet_jsonld",
        "vg": "kgnav.knowledge.loaders:read_vg_relations",
        "vg-sgg": "kgnav.knowledge.vg:load_sgg_dicts",
        "rdf": "kgnav.knowledge.rdf:read_rdf",
        "csv": "kgnav.knowledge.loaders:read_table",
        "triples": "kgnav.knowledge.loaders:read_triple_lines",
        "store": "kgnav.knowledge.persist:open_store",
    },
    # knowledge file formats (`kgnav kg load --format`): one reader signature, kgnav.knowledge.load's dispatch
    "format": {
        name: f"kgnav.knowledge.formats:{name}" for name in ("conceptnet", "jsonld", "vg", "rdf", "csv", "triples")
    },
    # `kgnav run --planner`
    "planner": {
        "random": "kgnav.planners.random:RandomPlanner",
        "oracle": "kgnav.planners.oracle:OraclePlanner",
        "stop": "kgnav.planners.stop:StopPlanner",
        "frontier": "kgnav.planners.frontier:FrontierPlanner",
        "knowledge": "kgnav.planners.knowledge:KnowledgePlanner",
        # and each learned system's agent, by its folder (below)
    },
    # `kgnav run --env` (gymnasium.make("kgnav/House-v0") works too)
    "env": {
        "r2r": "kgnav.envs:make_r2r",
        "reverie": "kgnav.envs:make_reverie",
        "house": "kgnav.envs:make_house",
        "asknav": "kgnav.envs:make_asknav",
        "grid": "kgnav.envs:make_grid",
        "objectnav": "kgnav.envs.objectnav:make_objectnav",
    },
    # learned systems (kgnav.systems): `kgnav train <name>` and the can-learn meta tests, one per folder
    "system": {name: f"kgnav.systems.{name}:SYSTEM" for name in _system_folders()},
    # `kgnav run --wrapper`
    "wrapper": {"teacher": "kgnav.envs.wrappers:TeacherSignals", "assistant": "kgnav.envs.assistant:AskForHelp"},
}
BUILTINS["planner"].update({name: f"kgnav.systems.{name}.agent:PLANNER" for name in _system_folders(agents=True)})
for _kind, _table in BUILTINS.items():
    for _name, _path in _table.items():
        register(_kind, _name, _path)
