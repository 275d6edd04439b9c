"""ASKNAV's tasks: "Find [O] in [R]" on procedural houses with ASKNAV's vocabulary and placement (its label files)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from kgnav.datasets.vln import Episode
from kgnav.envs.house import HouseGenerator, HousePriors
from kgnav.envs.scene import Scene
from kgnav.envs.tasks import ASKNAV_SPLITS, UNSEEN_OFFSET, HouseTasks, NavTask
from kgnav.errors import ConfigError, DataNotFound
from kgnav.graph.algorithms import path_to_nearest, shortest_hops
from kgnav.knowledge.placement import Placement

__all__ = ["AskNavTasks", "asknav_placement", "hanna_vocabulary"]


def hanna_vocabulary(root: Path) -> tuple[list[str], dict[str, str]] | None:
    """ASKNAV's 289 object labels and room names from ``vnla_hanna_labels`` (None when absent).

    Returns:
        The object labels and a map from kgnav room type to the ASKNAV room name that names it
        ("laundry room" -> "laundryroom or mudroom" is matched with spaces removed).
    """
    objects_file, regions_file = root / "accepted_objects.txt", root / "region_label.txt"
    if not (objects_file.is_file() and regions_file.is_file()):
        return None
    objects = [line.strip() for line in objects_file.read_text().splitlines() if line.strip()]
    names = {}
    for line in regions_file.read_text().splitlines():
        if "=" in line and not line.strip().startswith("'-'"):
            name = line.split("=", 1)[1].strip().split("(")[0].strip()
            for alternative in name.split(" or "):
                names[alternative.replace(" ", "")] = name
    return objects, names


@lru_cache(maxsize=4)
def asknav_placement(labels_dir: str, conceptnet: str | None, categories: str | None) -> Placement:
    """Room weights for ASKNAV's labels from the shipped knowledge, a ConceptNet dump and the Matterport3D mapping.

    Raises:
        DataNotFound: A file that was named does not exist (with the fix).
    """
    from kgnav.knowledge import default_knowledge, load
    from kgnav.knowledge.placement import place_labels, read_category_mapping

    vocab = hanna_vocabulary(Path(labels_dir))
    if vocab is None:
        raise DataNotFound(
            labels_dir,
            what="ASKNAV labels (accepted_objects.txt, region_label.txt)",
            fix="point at the vnla_hanna_labels folder (shared data: knowledge/)",
        )
    if conceptnet is not None and not Path(conceptnet).is_file():
        raise DataNotFound(
            conceptnet,
            what="ConceptNet AtLocation dump",
            fix="point at AtLocation.csv (shared: knowledge/aloof_conceptnet56_household)",
        )
    kg = default_knowledge()
    rooms = HousePriors(kg).rooms
    cn = load([conceptnet]) if conceptnet is not None else None
    mapping = read_category_mapping(categories) if categories is not None else None
    return place_labels(vocab[0], rooms, kg, cn, mapping)


class AskNavTasks(HouseTasks):
    """ASKNAV-style "Find [O] in [R]" episodes on procedural houses.

    Goals are the viewpoints nearest each instance of class O in rooms of type R; success is stopping
    within :data:`ASKNAV_SUCCESS_RADIUS` of one (VNLA ``success_radius`` 2.0).

    Splits (:data:`ASKNAV_SPLITS`): ``train`` draws houses ``0 ..``; ``val_seen`` reuses those houses
    (the same seeds, so the same houses) with episodes from its own random stream; ``val_unseen`` draws
    houses from seeds offset by :data:`UNSEEN_OFFSET`, which no training house shares.

    Args:
        labels_dir: ``vnla_hanna_labels`` folder; its 289-object vocabulary is used (the labels some
            knowledge places, :func:`asknav_placement`) when present, the shipped knowledge base's otherwise.
        split: ``"train"``, ``"val_seen"`` or ``"val_unseen"``.
        conceptnet: ConceptNet ``AtLocation`` dump that places more of the labels (with ``labels_dir``).
        categories: Matterport3D ``category_mapping.tsv``, the same.
        train_houses: Houses of the training split (``val_seen`` must stay within them).
        seed: As :class:`HouseTasks`.
        episodes: As :class:`HouseTasks`.
        per_house: As :class:`HouseTasks`.
        max_hops: As :class:`HouseTasks`.
    """

    kind = "asknav"

    def __init__(
        self,
        seed: int = 0,
        episodes: int = 100,
        per_house: int = 10,
        labels_dir: Path | None = None,
        max_hops: int = 24,
        generator: HouseGenerator | None = None,
        split: str = "train",
        conceptnet: Path | None = None,
        categories: Path | None = None,
        train_houses: int = ASKNAV_SPLITS["train"][0],
    ) -> None:
        if split not in ASKNAV_SPLITS:
            raise ConfigError("split", split, fix=f"one of {', '.join(ASKNAV_SPLITS)}")
        vocab = hanna_vocabulary(labels_dir) if labels_dir is not None else None
        self.room_names: dict[str, str] = {}
        self.placement: Placement | None = None
        if generator is None and vocab is not None:
            assert labels_dir is not None
            self.placement = asknav_placement(str(labels_dir), _opt(conceptnet), _opt(categories))
            priors = HousePriors(placement=self.placement)
            generator = HouseGenerator(priors)
            self.room_names = {r: vocab[1].get(r.replace(" ", ""), r) for r in priors.rooms}
        super().__init__(seed, episodes, per_house, generator, max_hops)
        self.split = split
        houses = -(-episodes // per_house)
        if split == "val_seen":
            if houses > train_houses:
                raise ConfigError(
                    "episodes",
                    episodes,
                    fix=f"val_seen reuses the {train_houses} training houses: at most "
                    f"{train_houses * per_house} episodes at {per_house} per house",
                )
            self.stream = (1,)
        elif split == "val_unseen":
            self.house_offset, self.house_prefix, self.stream = UNSEEN_OFFSET, f"house{seed}-u", (2,)
        self.vocabulary_source = "vnla_hanna_labels" if vocab is not None else "shipped knowledge"

    def goal_mask(
        self, goal_distance: NDArray[np.float64], goals: NDArray[np.int64], radius: float
    ) -> NDArray[np.bool_]:
        """Within ``radius`` of a goal, inclusive (VNLA's ``success_radius`` test is ``<=``)."""
        out: NDArray[np.bool_] = goal_distance <= radius
        return out

    def _task(self, scene: Scene, rng: np.random.Generator, i: int) -> NavTask:
        g, rooms = scene.graph, scene.node_rooms or ()
        pairs = sorted({(o.name, o.room or "") for o in scene.objects if o.node >= 0})
        for _ in range(100):
            name, room = pairs[int(rng.integers(len(pairs)))]
            goals = sorted({o.node for o in scene.objects if o.name == name and o.room == room})
            starts = [v for v in range(g.num_nodes) if rooms[v] != room]
            start = starts[int(rng.integers(len(starts)))] if starts else 0
            if 0 < shortest_hops(g, start, goals) <= self.max_hops:
                break
        path = path_to_nearest(g, start, goals)
        article = "an" if name[0] in "aeiou" else "a"
        text = f"Find {article} {name} in the {self.room_names.get(room, room)}."
        ep = Episode(
            f"{scene.scan}-{i}_0",
            scene.scan,
            path,
            text,
            float(rng.uniform(-np.pi, np.pi)),
            "r2r",
            tuple(g.ids[v] for v in goals),
        )
        return NavTask(ep, self.kind, target=name, room=room)


def _opt(path: Path | None) -> str | None:
    return None if path is None else str(path)
