"""Gymnasium environments: real-scan R2R / REVERIE, procedural houses, ASKNAV, SF-ODNav grid worlds.

Every environment is named in kgnav's registry (``kgnav.registry.get("env", name)``, the ``--env``
names of the CLI) and in Gymnasium's (``gymnasium.make("kgnav/House-v0")``).

Examples:
    >>> env = make("house", episodes=3, seed=1)
    >>> obs, info = env.reset(seed=0, options={"episode": 0})
    >>> obs["instruction"].split()[0] in {"Go", "Find", "Walk", "Head"}
    True
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from kgnav.paths import data_root
from kgnav.registry import get

from .asknav_tasks import AskNavTasks
from .assistant import AskForHelp, AskRules, Assistant
from .grid_env import GridNavEnv
from .house import HouseConfig, HouseGenerator, HousePriors
from .nav_env import DUET_MAX_STEPS, GraphNavEnv
from .nav_state import DetectorNoise, NavState
from .rewards import AZHPHighLevelReward, HSPNavReward, azhp_high_level, azhp_low_level, hspnav_reward, sfodnav_reward
from .scene import Room, Scene, SceneObject, scene_from_reverie
from .tasks import ASKNAV_SPLITS, HouseTasks, NavTask, ScanTasks, TaskSet
from .teacher import r2r_teacher_action, shortest_path_action
from .wrappers import TeacherSignals, wrap

__all__ = [
    "AZHPHighLevelReward",
    "AskForHelp",
    "AskNavTasks",
    "AskRules",
    "Assistant",
    "DetectorNoise",
    "GraphNavEnv",
    "GridNavEnv",
    "HSPNavReward",
    "HouseConfig",
    "HouseGenerator",
    "HousePriors",
    "HouseTasks",
    "NavState",
    "NavTask",
    "Room",
    "ScanTasks",
    "Scene",
    "SceneObject",
    "TaskSet",
    "TeacherSignals",
    "azhp_high_level",
    "azhp_low_level",
    "hspnav_reward",
    "make",
    "make_asknav",
    "make_grid",
    "make_house",
    "make_r2r",
    "make_reverie",
    "r2r_teacher_action",
    "scene_from_reverie",
    "sfodnav_reward",
    "shortest_path_action",
    "vln_paths",
    "wrap",
]

HOUSE_MAX_STEPS = 40
"""Step limit on houses (they are about as large as a Matterport3D scan, explored without a map)."""
ASKNAV_MAX_STEPS = 25
"""VNLA / ASKNAV ``max_episode_length``."""


def vln_paths(
    task: str, split: str, connectivity: str | Path | None, annotations: str | Path | None, objects: str | Path | None
) -> tuple[Path, Path, Path | None]:
    """The connectivity folder, annotation file and objects file of ``task``'s ``split`` (``None``: defaults)."""
    root = data_root()
    conn = Path(connectivity) if connectivity else root / "mp3d_connectivity"
    name = f"R2R_{split}.json" if task == "r2r" else f"REVERIE_v2_{split}.json"
    ann = Path(annotations) if annotations else root / "vln_annotations" / name
    obj = Path(objects) if objects else (root / "vln_annotations" / "REVERIE_objects_by_viewpoint.json")
    return conn, ann, obj if (task == "reverie" or objects) else None


def make_r2r(
    split: str = "val_seen",
    connectivity: str | Path | None = None,
    annotations: str | Path | None = None,
    objects: str | Path | None = None,
    max_steps: int = DUET_MAX_STEPS,
    **kwargs: Any,
) -> GraphNavEnv:
    """R2R on the real scans (data under ``$KGNAV_DATA`` unless paths are given)."""
    conn, ann, obj = vln_paths("r2r", split, connectivity, annotations, objects)
    return GraphNavEnv(ScanTasks(conn, ann, obj, kind="r2r"), max_steps=max_steps, **kwargs)


def make_reverie(
    split: str = "val_seen",
    connectivity: str | Path | None = None,
    annotations: str | Path | None = None,
    objects: str | Path | None = None,
    max_steps: int = DUET_MAX_STEPS,
    **kwargs: Any,
) -> GraphNavEnv:
    """REVERIE on the real scans, with objects per viewpoint and optional detector noise."""
    conn, ann, obj = vln_paths("reverie", split, connectivity, annotations, objects)
    return GraphNavEnv(ScanTasks(conn, ann, obj, kind="reverie"), max_steps=max_steps, **kwargs)


def make_house(
    seed: int = 0,
    episodes: int = 100,
    per_house: int = 10,
    max_steps: int = HOUSE_MAX_STEPS,
    config: HouseConfig | None = None,
    **kwargs: Any,
) -> GraphNavEnv:
    """Find-the-object episodes on procedural houses drawn from the shipped knowledge."""
    tasks = HouseTasks(seed, episodes, per_house, HouseGenerator(config=config), max_hops=max_steps - 1)
    return GraphNavEnv(tasks, max_steps=max_steps, **kwargs)


def make_asknav(
    seed: int = 0,
    episodes: int | None = 100,
    per_house: int | None = None,
    max_steps: int = ASKNAV_MAX_STEPS,
    labels_dir: str | Path | None = None,
    split: str = "train",
    conceptnet: str | Path | None = None,
    categories: str | Path | None = None,
    **kwargs: Any,
) -> GraphNavEnv:
    """ASKNAV "Find [O] in [R]" on procedural houses (ASKNAV's vocabulary when its label files are present).

    ``split`` is ``train``, ``val_seen`` or ``val_unseen`` (:data:`~kgnav.envs.tasks.ASKNAV_SPLITS`: 600
    houses × 20 training episodes, 1,000 per evaluation split); ``episodes=None`` takes the split's full
    size, ``per_house=None`` its episodes per house. The vocabulary is ASKNAV's labels that the shipped
    knowledge, ConceptNet's ``AtLocation`` dump and the Matterport3D category mapping place (shared data
    found under ``$KGNAV_DATA``; the paths can be given). ``actions="local"`` gives the paper's action space.
    """
    knowledge = data_root() / "knowledge"
    folder = Path(labels_dir) if labels_dir else knowledge / "vnla_hanna_labels"
    cn = Path(conceptnet) if conceptnet else knowledge / "aloof_conceptnet56_household" / "AtLocation.csv"
    cats = Path(categories) if categories else knowledge / "matterport3d_metadata" / "category_mapping.tsv"
    houses, default_per_house = ASKNAV_SPLITS.get(split, (1, 1))
    per = per_house if per_house is not None else default_per_house
    count = episodes if episodes is not None else houses * per
    tasks = AskNavTasks(
        seed,
        count,
        per,
        folder if folder.is_dir() else None,
        max_hops=max_steps - 1,
        split=split,
        conceptnet=cn if (conceptnet or cn.is_file()) else None,
        categories=cats if (categories or cats.is_file()) else None,
    )
    return GraphNavEnv(tasks, max_steps=max_steps, **kwargs)


def make_grid(world: str = "env1", **kwargs: Any) -> GridNavEnv:
    """SF-ODNav's image grid world or region (``"env1"``, ``"env2"``, ``"X1"``, ``"E3"``, ...; see ``layout``)."""
    return GridNavEnv(world, **kwargs)


ENVS = {"r2r": make_r2r, "reverie": make_reverie, "house": make_house, "asknav": make_asknav, "grid": make_grid}
GYM_IDS = {
    "r2r": "kgnav/R2R-v0",
    "reverie": "kgnav/REVERIE-v0",
    "house": "kgnav/House-v0",
    "asknav": "kgnav/AskNav-v0",
    "grid": "kgnav/Grid-v0",
    "objectnav": "kgnav/ObjectNav-v0",
}
for _name, _factory in ENVS.items():  # kgnav's names are registered in kgnav.registry (objectnav below)
    if GYM_IDS[_name] not in gym.registry:
        gym.register(GYM_IDS[_name], entry_point=f"kgnav.envs:{_factory.__name__}")
if "kgnav/ObjectNav-v0" not in gym.registry:  # built on demand (it imports scipy's distance transforms)
    gym.register("kgnav/ObjectNav-v0", entry_point="kgnav.envs.objectnav:make_objectnav")


def make(name: str, **kwargs: Any) -> gym.Env[Any, Any]:
    """Build a registered environment by its kgnav name."""
    env: gym.Env[Any, Any] = get("env", name)(**kwargs)
    return env
