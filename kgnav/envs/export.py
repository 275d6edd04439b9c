"""Write procedural episodes out in the real-data formats, so ``kgnav eval`` scores them like real scans.

A folder gets ``connectivity/<scan>_connectivity.json`` per house, ``annotations.json`` (REVERIE records
for find-the-object houses, R2R records for ASKNAV) and ``objects.json`` (REVERIE objects by viewpoint).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from .tasks import HouseTasks


def export_tasks(tasks: HouseTasks, indices: Sequence[int], folder: str | Path) -> dict[str, Path]:
    """Write the scenes and episodes ``indices`` of a house task set; returns the paths written."""
    root = Path(folder)
    conn = root / "connectivity"
    conn.mkdir(parents=True, exist_ok=True)
    objects: dict[str, dict[str, list[list[object]]]] = {}
    for scene in tasks.scenes(indices):
        (conn / f"{scene.scan}_connectivity.json").write_text(json.dumps(scene.to_connectivity()))
        objects[scene.scan] = scene.objects_by_viewpoint()
    records = []
    for i in indices:
        _, task = tasks.get(i)
        ep = task.episode
        base = ep.instr_id.rsplit("_", 1)[0]
        rec: dict[str, object] = {
            "scan": ep.scan,
            "path": list(ep.path),
            "instructions": [ep.instruction],
            "heading": ep.heading,
        }
        if ep.task == "reverie":
            rec.update(id=base, objId=ep.obj_id)
        else:
            rec.update(path_id=base)
        records.append(rec)
    paths = {"connectivity": conn, "annotations": root / "annotations.json", "objects": root / "objects.json"}
    paths["annotations"].write_text(json.dumps(records))
    paths["objects"].write_text(json.dumps(objects))
    return paths
