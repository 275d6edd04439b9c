"""Task sets: where episodes come from. Real scans (R2R, REVERIE), procedural houses, ASKNAV.

A task set answers ``len`` and ``get(i) -> (Scene, NavTask)``, and fixes the sizes that make an
environment's spaces fixed (most nodes, highest degree, most objects a viewpoint sees, label vocabulary).
Episode ``i`` of a house task set is the same for a given seed whoever asks, in whatever order.
"""

from __future__ import annotations

import string
from abc import ABC, abstractmethod
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from kgnav.datasets.vln import Episode, ObjectIndex, load_annotations, load_objects
from kgnav.errors import ConfigError, DataNotFound
from kgnav.graph import NavGraph
from kgnav.graph.algorithms import path_to_nearest, shortest_hops
from kgnav.graph.mp3d import MatterportScans

from .house import HouseGenerator
from .scene import Scene, SceneObject, scene_from_reverie

TaskKind = str  # "r2r" | "reverie" | "house" | "asknav"
F64 = NDArray[np.float64]
CHARSET = string.ascii_letters + string.digits + " .,;:!?'\"-()/&"


@dataclass(frozen=True)
class NavTask:
    """One episode and what an environment needs beyond the :class:`~kgnav.datasets.vln.Episode`.

    Attributes:
        episode: Instruction, path, goal viewpoints, target object.
        kind: ``"r2r"``, ``"reverie"``, ``"house"`` or ``"asknav"``.
        target: Target object class (houses, ASKNAV), for reports; never shown to an agent.
        room: Goal room type (ASKNAV).
    """

    episode: Episode
    kind: TaskKind
    target: str | None = None
    room: str | None = None


class TaskSet(ABC):
    """Episodes over scenes, with the sizes that fix an environment's spaces."""

    kind: TaskKind
    max_nodes: int
    max_degree: int
    max_objects: int
    labels: tuple[str, ...]
    rooms: tuple[str, ...] = ()
    max_instruction: int = 512
    charset: str = CHARSET

    @property
    def success_rule(self) -> str:
        """``"view"`` (stop where the target is visible: REVERIE, houses) or ``"radius"`` (R2R, ASKNAV)."""
        return "view" if self.kind in ("reverie", "house") else "radius"

    def goal_mask(
        self, goal_distance: NDArray[np.float64], goals: NDArray[np.int64], radius: float
    ) -> NDArray[np.bool_]:
        """Where stopping succeeds: the goal viewpoints (view rule), or strictly within ``radius`` (R2R's NE < 3 m)."""
        if self.success_rule == "view":
            mask = np.zeros(goal_distance.size, dtype=bool)
            mask[goals] = True
            return mask
        out: NDArray[np.bool_] = goal_distance < radius
        return out

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def get(self, i: int) -> tuple[Scene, NavTask]:
        """Scene and task of episode ``i``."""

    @abstractmethod
    def graphs(self, indices: Sequence[int]) -> dict[str, NavGraph]:
        """The graphs of the scenes of episodes ``indices``, by scan id (what ``kgnav eval`` needs)."""

    def check_index(self, i: int) -> int:
        """``i`` when it names an episode; raises :class:`ConfigError` otherwise."""
        if not 0 <= i < len(self):
            raise ConfigError("episode", i, fix=f"choose an episode in 0..{len(self) - 1}")
        return i


class ScanTasks(TaskSet):
    """R2R or REVERIE episodes on real Matterport3D connectivity graphs.

    Args:
        connectivity: Folder of ``<scan>_connectivity.json`` files (or a loaded :class:`MatterportScans`).
        annotations: R2R / REVERIE annotation file, or parsed episodes.
        objects: REVERIE objects-by-viewpoint file or index (needed for REVERIE goals and labels).
        kind: ``"r2r"`` or ``"reverie"``; read from the annotations when omitted.
    """

    def __init__(
        self,
        connectivity: str | Path | Mapping[str, NavGraph],
        annotations: str | Path | Sequence[Episode],
        objects: str | Path | ObjectIndex | None = None,
        kind: TaskKind | None = None,
    ) -> None:
        self.scans = connectivity if isinstance(connectivity, Mapping) else MatterportScans(connectivity)
        self.objects = load_objects(objects) if isinstance(objects, str | Path) else objects
        if isinstance(annotations, str | Path):
            episodes = load_annotations(annotations, objects=self.objects)
        else:
            episodes = list(annotations)
        self.episodes = [e for e in episodes if e.scan in self.scans]
        if not self.episodes:
            raise DataNotFound(str(annotations), what="episodes on the given scans", fix="check --connectivity")
        self.kind = kind or self.episodes[0].task
        if self.kind == "reverie" and self.objects is None:
            raise ConfigError("objects", None, fix="REVERIE needs the objects-by-viewpoint file (--objects)")
        used = sorted({e.scan for e in self.episodes})
        self.max_nodes = max(self.scans[s].num_nodes for s in used)
        self.max_degree = max(int(self.scans[s].degree().max()) for s in used)
        names: set[str] = set()
        most = 1
        if self.objects is not None:
            for scan in used:
                for rows in self.objects.by_viewpoint.get(scan, {}).values():
                    most = max(most, len(rows))
                    names.update(n.replace("#", " ").replace("_", " ").strip() for _, n, _ in rows)
        self.max_objects = most
        self.labels = tuple(sorted(names))
        self.max_instruction = max(len(e.instruction) for e in self.episodes)
        self.charset = "".join(sorted(set(CHARSET).union(*(e.instruction for e in self.episodes))))
        self._scenes: dict[str, Scene] = {}

    def __len__(self) -> int:
        return len(self.episodes)

    def scene(self, scan: str) -> Scene:
        """The scene of ``scan`` (built once)."""
        if scan not in self._scenes:
            self._scenes[scan] = scene_from_reverie(self.scans[scan], self.objects, scan)
        return self._scenes[scan]

    def get(self, i: int) -> tuple[Scene, NavTask]:
        """The scan's scene and episode ``i``."""
        ep = self.episodes[self.check_index(i)]
        return self.scene(ep.scan), NavTask(ep, self.kind)

    def graphs(self, indices: Sequence[int]) -> dict[str, NavGraph]:
        """The scans of episodes ``indices``."""
        return {s: self.scans[s] for s in sorted({self.episodes[i].scan for i in indices})}


HOUSE_TEMPLATES = (
    "Go to the {room} and bring me the {thing}.",
    "Find the {thing} in the {room}.",
    "Walk into the {room} and look for the {thing}.",
    "Head to the {room} and stop next to the {thing}.",
)
RELATION_TEMPLATES = ("Go to the {room} and bring me the {thing} {rel} the {other}.",)


class HouseTasks(TaskSet):
    """Find-the-object episodes on procedural houses (REVERIE-style: stop where the object is visible, name it).

    Episode ``i`` lies in house ``i // per_house``; houses and episodes follow from ``seed`` alone.

    Args:
        seed: Seed of the whole set.
        episodes: Number of episodes.
        per_house: Episodes per house.
        generator: House generator (shipped knowledge, default config when omitted).
        max_hops: Longest allowed shortest path (edges) start → goal, so that every episode fits the
            environment's step limit.
        max_nodes: Largest house the spaces admit.
    """

    kind = "house"
    max_degree = 24
    max_objects = 32

    def __init__(
        self,
        seed: int = 0,
        episodes: int = 100,
        per_house: int = 10,
        generator: HouseGenerator | None = None,
        max_hops: int = 30,
        max_nodes: int = 512,
    ) -> None:
        if episodes < 1 or per_house < 1:
            raise ConfigError("episodes", episodes, fix="ask for at least one episode and one per house")
        self.seed, self.n, self.per_house, self.max_hops, self.max_nodes = (
            seed,
            episodes,
            per_house,
            max_hops,
            max_nodes,
        )
        self.generator = generator or HouseGenerator()
        self.labels = tuple(sorted(set(self.generator.priors.objects)))
        self.rooms = tuple(self.generator.priors.rooms)
        self.max_instruction = 200
        self.cache_size = 4  # houses kept (lock-step copies of an env raise it)
        self._houses: OrderedDict[int, Scene] = OrderedDict()
        self.house_offset = 0  # house h is drawn from seed * 1_000_003 + house_offset + h
        self.house_prefix = f"house{seed}-"  # its scan id is house_prefix + h
        self.stream: tuple[int, ...] = ()  # appended to each episode's seed sequence (a split's own draws)

    def __len__(self) -> int:
        return self.n

    def house(self, h: int) -> Scene:
        """House ``h`` of this set (the last few are cached)."""
        scene = self._houses.get(h)
        if scene is None:
            seed = self.seed * 1_000_003 + self.house_offset + h
            scene = self.generator.generate(seed=seed, scan=f"{self.house_prefix}{h}")
            if scene.graph.num_nodes > self.max_nodes or int(scene.graph.degree().max()) > self.max_degree:
                raise ConfigError("max_nodes", self.max_nodes, fix=f"house {h} has {scene.graph.num_nodes} nodes")
            self._houses[h] = scene
            if len(self._houses) > self.cache_size:
                self._houses.popitem(last=False)
        return scene

    def get(self, i: int) -> tuple[Scene, NavTask]:
        """House ``i // per_house`` and its episode ``i`` (deterministic)."""
        h = self.check_index(i) // self.per_house
        scene = self.house(h)
        rng = np.random.default_rng([self.seed, h, i % self.per_house, *self.stream])
        return scene, self._task(scene, rng, i)

    def _task(self, scene: Scene, rng: np.random.Generator, i: int) -> NavTask:
        g, rooms = scene.graph, scene.node_rooms or ()
        candidates = [k for k, seen in enumerate(scene.seen_from) if seen.size]
        for _ in range(100):
            k = candidates[int(rng.integers(len(candidates)))]
            obj = scene.objects[k]
            starts = [v for v in range(g.num_nodes) if rooms[v] != obj.room]
            start = starts[int(rng.integers(len(starts)))] if starts else 0
            goals = scene.seen_from[k].tolist()
            hops = shortest_hops(g, start, goals)
            if 0 < hops <= self.max_hops:
                break
        path = path_to_nearest(g, start, goals)
        instruction = self._instruction(scene, obj, rng)
        ep = Episode(
            f"{scene.scan}-{i}_0",
            scene.scan,
            path,
            instruction,
            float(rng.uniform(-np.pi, np.pi)),
            "reverie",
            tuple(g.ids[v] for v in goals),
            obj.obj_id,
        )
        return NavTask(ep, self.kind, target=obj.name, room=obj.room)

    def _instruction(self, scene: Scene, obj: SceneObject, rng: np.random.Generator) -> str:
        thing = f"{obj.colour} {obj.name}" if obj.colour else obj.name
        if obj.relations and rng.random() < 0.5:
            rel, other = obj.relations[int(rng.integers(len(obj.relations)))]
            template = RELATION_TEMPLATES[0]
            other_name = scene.objects[scene.object_index[other]].name
            return template.format(room=obj.room, thing=thing, rel=rel, other=other_name)
        return HOUSE_TEMPLATES[int(rng.integers(len(HOUSE_TEMPLATES)))].format(room=obj.room, thing=thing)

    def graphs(self, indices: Sequence[int]) -> dict[str, NavGraph]:
        """The houses of episodes ``indices``."""
        out = {}
        for h in sorted({i // self.per_house for i in indices}):
            scene = self.house(h)
            out[scene.scan] = scene.graph
        return out

    def scenes(self, indices: Sequence[int]) -> list[Scene]:
        """The distinct scenes of episodes ``indices``."""
        return [self.house(h) for h in sorted({i // self.per_house for i in indices})]


ASKNAV_SPLITS = {"train": (600, 20), "val_seen": (500, 2), "val_unseen": (100, 10)}
"""Houses × episodes per house of each ASKNAV split on procedural houses (12,000 training episodes, 1,000 per
evaluation split). ``val_seen`` reuses training houses 0-499 with its own starts and targets; ``val_unseen``
draws houses no training split shares."""
UNSEEN_OFFSET = 500_000
"""House seeds of ``val_unseen`` start here (far beyond any training house index)."""
