"""Matterport3D connectivity graphs (the R2R / REVERIE / SOON viewpoint topology).

The official rules, as the Matterport3D simulator's ``connectivity/README.md`` and its R2R evaluator
apply them: one node per ``included`` viewpoint; an undirected edge wherever both ends are included and
``unobstructed`` holds; edge weight = Euclidean distance between the pose translations (row-major 4x4
pose, indices 3, 7, 11). ``height`` and ``visible`` are kept as node attributes.

Examples:
    >>> from kgnav.graph.mp3d import parse_connectivity
    >>> records = [
    ...     {"image_id": "a", "pose": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "included": True,
    ...      "visible": [False, True], "unobstructed": [False, True], "height": 1.5},
    ...     {"image_id": "b", "pose": [1, 0, 0, 2, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], "included": True,
    ...      "visible": [True, False], "unobstructed": [True, False], "height": 1.5}]
    >>> g = parse_connectivity(records, name="toy")
    >>> g.num_nodes, g.num_edges, g.distance("a", "b")
    (2, 1, 2.0)
"""

from __future__ import annotations

import numbers
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import DataFormatError, DataNotFound, NodeNotFound
from kgnav.graph.navgraph import NavGraph
from kgnav.jsonio import read_json

__all__ = ["MatterportScans", "load_connectivity", "parse_connectivity", "read_json"]

SUFFIX = "_connectivity.json"


def load_connectivity(path: str | Path, name: str | None = None) -> NavGraph:
    """Load one ``<scan>_connectivity.json`` file as a :class:`NavGraph` named after its scan."""
    path = Path(path)
    scan = name or scan_id(path)
    return parse_connectivity(read_json(path, what="connectivity file"), name=scan, source=str(path))


def scan_id(path: Path) -> str:
    """The scan a connectivity file holds: its name without ``_connectivity.json`` (or ``.json``)."""
    name = path.name
    return name.removesuffix(SUFFIX) if name.endswith(SUFFIX) else name.removesuffix(".json")


def parse_connectivity(records: object, *, name: str = "", source: str | None = None) -> NavGraph:
    """Build the navigation graph of one scan from its parsed connectivity records.

    Raises:
        DataFormatError: Naming the file and record index, when a record lacks a field, a pose is not
            16 numbers, ``visible`` / ``unobstructed`` are ragged or asymmetric, or ids repeat.
    """
    src = source or name or None
    if not isinstance(records, list):
        raise DataFormatError(f"expected a JSON array of viewpoint records, got {type(records).__name__}", source=src)
    n = len(records)
    fast = _fast_arrays(records, n)
    if fast is None:  # something is malformed: find and name the first bad record
        for k, rec in enumerate(records):
            _check_record(rec, k, n, src)
        raise DataFormatError("malformed connectivity records", source=src)  # pragma: no cover
    ids, poses, included, heights, unob, visible = fast
    seen: dict[str, int] = {}
    for k, image_id in enumerate(ids):
        if image_id in seen:
            raise DataFormatError(
                f"duplicate image_id {image_id!r} (first at record {seen[image_id]})",
                source=src,
                record=k,
                fix="each viewpoint must appear once",
            )
        seen[image_id] = k
    asym = np.argwhere(unob != unob.T)
    if asym.size:
        i, j = (int(x) for x in asym[0])
        raise DataFormatError(
            f"'unobstructed' is asymmetric: record {i}[{j}] = {bool(unob[i, j])} but record {j}[{i}] = "
            f"{bool(unob[j, i])}",
            source=src,
            record=min(i, j),
            fix="the navigability relation must be symmetric",
        )
    keep = np.flatnonzero(included)
    sub = unob[np.ix_(keep, keep)]
    rows, cols = np.nonzero(np.triu(sub, k=1))
    pos = poses[keep][:, [3, 7, 11]]
    return NavGraph.from_edges(
        [ids[i] for i in keep],
        pos,
        np.stack([rows, cols], axis=1),
        attrs={"height": heights[keep], "visible": visible[np.ix_(keep, keep)]},
        name=name,
        meta={"records": n, "source": src},
    )


_Arrays = tuple[
    list[str], NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]
]


def _fast_arrays(records: list[Any], n: int) -> _Arrays | None:
    """All fields as arrays in a few C-level conversions, or ``None`` if any record is malformed."""
    if n == 0:
        return [], np.zeros((0, 16)), np.zeros(0, bool), np.zeros(0), np.zeros((0, 0), bool), np.zeros((0, 0), bool)
    try:
        ids = [r["image_id"] for r in records]
        poses = np.array([r["pose"] for r in records])
        included = np.array([r["included"] for r in records])
        heights = np.array([r.get("height", float("nan")) for r in records])
        unob = np.array([r["unobstructed"] for r in records])
        visible = np.array([r["visible"] for r in records])
    except (TypeError, KeyError, ValueError, AttributeError):
        return None
    well_formed = (
        all(isinstance(i, str) and i for i in ids)
        and poses.shape == (n, 16)
        and poses.dtype.kind in "fiu"
        and included.dtype == np.bool_
        and heights.dtype.kind in "fiu"
        and unob.shape == (n, n)
        and unob.dtype == np.bool_
        and visible.shape == (n, n)
        and visible.dtype == np.bool_
    )
    if not well_formed or (n and included.shape != (n,)):
        return None
    return ids, poses.astype(np.float64), included, heights.astype(np.float64), unob, visible


def _check_record(rec: object, k: int, n: int, src: str | None) -> tuple[str, Sequence[float], bool, float]:
    if not isinstance(rec, dict):
        raise DataFormatError(f"expected an object, got {type(rec).__name__}", source=src, record=k)
    for field in ("image_id", "pose", "included", "unobstructed", "visible"):
        if field not in rec:
            raise DataFormatError(f"missing field {field!r}", source=src, record=k)
    image_id, pose = rec["image_id"], rec["pose"]
    if not isinstance(image_id, str) or not image_id:
        raise DataFormatError(f"image_id {image_id!r} is not a non-empty string", source=src, record=k)
    if not (isinstance(pose, list) and len(pose) == 16 and all(_is_number(x) for x in pose)):
        size = len(pose) if isinstance(pose, list) else type(pose).__name__
        raise DataFormatError(
            f"pose of {image_id!r} is {size!r}, not 16 numbers",
            source=src,
            record=k,
            fix="pose must be the 4x4 row-major camera-to-world matrix",
        )
    for field in ("unobstructed", "visible"):
        row = rec[field]
        if not (isinstance(row, list) and len(row) == n and all(isinstance(x, bool) for x in row)):
            size = len(row) if isinstance(row, list) else type(row).__name__
            raise DataFormatError(
                f"{field!r} of {image_id!r} has {size} entries (or non-booleans); the file has {n} records",
                source=src,
                record=k,
                fix=f"{field!r} needs one boolean per record in the file",
            )
    if not isinstance(rec["included"], bool):
        raise DataFormatError(f"'included' is {rec['included']!r}, not a boolean", source=src, record=k)
    height = rec.get("height", float("nan"))
    if not _is_number(height):
        raise DataFormatError(f"'height' is {height!r}, not a number", source=src, record=k)
    return image_id, pose, rec["included"], float(height)


def _is_number(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


class MatterportScans(Mapping[str, NavGraph]):
    """The scans of a connectivity folder (or one file), loaded lazily by scan id and cached.

    Args:
        path: A directory of ``<scan>_connectivity.json`` files, or one connectivity file
            (``<scan>_connectivity.json`` or ``<scan>.json``).

    Examples:
        >>> from kgnav.paths import REPO_ROOT
        >>> scans = MatterportScans(REPO_ROOT / "examples" / "data" / "toyhouse.json")
        >>> list(scans), scans["toyhouse"].num_nodes
        (['toyhouse'], 9)
    """

    def __init__(self, path: str | Path) -> None:
        root = Path(path)
        if root.is_file():
            files = {scan_id(root): root}
        elif root.is_dir():
            files = {p.name.removesuffix(SUFFIX): p for p in sorted(root.glob(f"*{SUFFIX}"))}
            if not files:
                raise DataNotFound(root, what=f"*{SUFFIX} files", fix="point at a Matterport3D connectivity folder")
        else:
            raise DataNotFound(root, what="connectivity folder or file")
        self.root = root
        self._files = files
        self._cache: dict[str, NavGraph] = {}

    def __getitem__(self, scan: str) -> NavGraph:
        graph = self._cache.get(scan)
        if graph is None:
            if scan not in self._files:
                raise NodeNotFound(
                    scan, where=f"connectivity folder {self.root}", fix="use a scan id from scans.keys()"
                )
            graph = self._cache[scan] = load_connectivity(self._files[scan], name=scan)
        return graph

    def __iter__(self) -> Iterator[str]:
        return iter(self._files)

    def __len__(self) -> int:
        return len(self._files)

    def __contains__(self, scan: object) -> bool:
        return scan in self._files
