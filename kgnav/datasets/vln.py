"""R2R and REVERIE annotations, REVERIE object placements, and prediction files.

Annotation files are detected by their fields: REVERIE records carry ``objId`` (and an ``id`` of the
form ``"<path_id>_<objId>"``), R2R records carry ``path_id``. Each instruction of a record becomes one
:class:`Episode` whose ``instr_id`` is ``"<path_id>_<k>"`` (R2R) or ``"<id>_<k>"`` (REVERIE), the ids
that the official evaluators and DUET use.

Examples:
    >>> eps = parse_annotations([{"scan": "s", "path_id": 7, "path": ["a", "b"], "heading": 0.0,
    ...                           "instructions": ["go", "walk"], "distance": 2.0}])
    >>> [e.instr_id for e in eps], eps[0].goal_viewpoints
    (['7_0', '7_1'], ('b',))
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import accumulate, chain
from operator import itemgetter
from pathlib import Path
from typing import Any, Literal

from kgnav.errors import ConfigError, DataFormatError, PredictionError
from kgnav.jsonio import paused_gc, read_json

__all__ = [
    "Episode",
    "ObjectIndex",
    "Prediction",
    "Task",
    "load_annotations",
    "load_objects",
    "load_predictions",
    "parse_annotations",
    "parse_predictions",
    "parse_trajectory",
]

Task = Literal["r2r", "reverie"]


@dataclass(frozen=True)
class Episode:
    """One instruction on one scan, with everything scoring needs.

    Attributes:
        instr_id: ``"<path_id>_<k>"`` (R2R) or ``"<id>_<k>"`` (REVERIE).
        scan: Matterport3D scan id.
        path: The ground-truth viewpoint path, start to goal.
        instruction: The instruction text.
        heading: Start heading in radians.
        task: ``"r2r"`` or ``"reverie"``.
        goal_viewpoints: Where stopping counts as success: the path's end (R2R), or every viewpoint
            from which the target object is visible (REVERIE).
        obj_id: The REVERIE target object id, as text.
        distance: The annotated start–goal distance (R2R; metres, rounded to centimetres).
    """

    instr_id: str
    scan: str
    path: tuple[str, ...]
    instruction: str
    heading: float
    task: Task
    goal_viewpoints: tuple[str, ...]
    obj_id: str | None = None
    distance: float | None = None

    @property
    def start(self) -> str:
        """The start viewpoint."""
        return self.path[0]

    @property
    def goal(self) -> str:
        """The ground-truth path's last viewpoint."""
        return self.path[-1]


@dataclass(frozen=True)
class Prediction:
    """An agent's answer for one instruction: its trajectory and, for REVERIE, the object it names."""

    instr_id: str
    trajectory: tuple[str, ...]
    pred_objid: str | None = None


class ObjectIndex:
    """REVERIE object placements: ``scan -> viewpoint -> [[obj_id, name, n_views], ...]``.

    Answers which viewpoints see an object and which objects a viewpoint sees. Object ids are text.
    An object is seen from a viewpoint only where it has a visible view there (``n_views >= min_views``,
    1 by default): the official evaluators (REVERIE ``tasks/REVERIE/eval_release.py``, VLN-DUET
    ``map_nav_src/reverie/env.py``) skip objects whose ``visible_pos`` is empty, so such a viewpoint is
    no goal, and the environment does not show the object there. Rows with fewer views are counted in
    :attr:`hidden` (10,233 of the 38,293 rows of the shipped REVERIE file); ``min_views=0`` keeps them.

    Args:
        data: The parsed file.
        source: File name for messages.
        min_views: Fewest visible views for an object to count as seen from a viewpoint.
    """

    def __init__(
        self, data: Mapping[str, Mapping[str, Sequence[Sequence[object]]]], source: str = "", min_views: int = 1
    ) -> None:
        self.source, self.min_views, self.hidden = source, min_views, 0
        self.by_viewpoint: dict[str, dict[str, list[tuple[str, str, int]]]] = {}
        self._viewpoints: dict[tuple[str, str], list[str]] = {}
        if not isinstance(data, Mapping):
            raise DataFormatError("expected an object {scan: {viewpoint: [...]}}", source=source or None)
        for scan, vps in data.items():
            table = self.by_viewpoint[scan] = {}
            for vp, objs in vps.items():
                rows = [_object_row(o, scan, vp, source) for o in objs]
                table[vp] = [r for r in rows if r[2] >= min_views]
                self.hidden += len(rows) - len(table[vp])
                for obj_id, _, _ in table[vp]:
                    self._viewpoints.setdefault((scan, obj_id), []).append(vp)

    def viewpoints_seeing(self, scan: str, obj_id: str) -> tuple[str, ...]:
        """Viewpoints of ``scan`` from which object ``obj_id`` is visible (empty if none)."""
        return tuple(self._viewpoints.get((scan, str(obj_id)), ()))

    def objects_at(self, scan: str, viewpoint: str) -> list[tuple[str, str, int]]:
        """``(obj_id, name, n_views)`` for each object visible from ``viewpoint``."""
        return self.by_viewpoint.get(scan, {}).get(viewpoint, [])


def _object_row(row: Sequence[object], scan: str, vp: str, source: str) -> tuple[str, str, int]:
    if not (isinstance(row, list | tuple) and len(row) >= 2):
        raise DataFormatError(
            f"object entry {row!r} at {scan}/{vp} is not [obj_id, name, n_views]", source=source or None
        )
    n_views = row[2] if len(row) > 2 and isinstance(row[2], int) else 1
    return str(row[0]), str(row[1]), n_views


def load_objects(path: str | Path, min_views: int = 1) -> ObjectIndex:
    """Load a REVERIE objects-by-viewpoint file (objects count as seen where they have ``min_views`` views)."""
    return ObjectIndex(read_json(path, what="REVERIE objects file"), source=str(path), min_views=min_views)


def load_annotations(path: str | Path, objects: ObjectIndex | None = None, task: Task | None = None) -> list[Episode]:
    """Load an R2R or REVERIE annotation file as episodes (one per instruction)."""
    return parse_annotations(read_json(path, what="annotation file"), objects=objects, task=task, source=str(path))


def parse_annotations(
    records: object, objects: ObjectIndex | None = None, task: Task | None = None, source: str | None = None
) -> list[Episode]:
    """Episodes from parsed annotation records.

    Args:
        records: The JSON array of an R2R or REVERIE file.
        objects: Object placements; required for REVERIE goals.
        task: ``"r2r"`` or ``"reverie"``; detected from the fields when omitted.
        source: File name for messages.

    Raises:
        DataFormatError: A record lacks a field; the message names the record index and field.
        ConfigError: REVERIE annotations without object placements.
    """
    if not isinstance(records, list):
        raise DataFormatError("expected a JSON array of episodes", source=source)
    detected: Task = "reverie" if any(isinstance(r, dict) and "objId" in r for r in records) else "r2r"
    task = task or detected
    if task == "reverie" and objects is None:
        raise ConfigError(
            "objects",
            None,
            fix="REVERIE goals need object placements: pass --objects REVERIE_objects_by_viewpoint.json",
        )
    episodes: list[Episode] = []
    with paused_gc():
        for k, rec in enumerate(records):
            episodes.extend(_episodes_of(rec, k, task, objects, source))
    return episodes


def _field(rec: Mapping[str, object], name: str, k: int, source: str | None) -> object:
    if name not in rec:
        raise DataFormatError(f"missing field {name!r}", source=source, record=k)
    return rec[name]


def _episodes_of(rec: object, k: int, task: Task, objects: ObjectIndex | None, source: str | None) -> list[Episode]:
    if not isinstance(rec, dict):
        raise DataFormatError(f"expected an object, got {type(rec).__name__}", source=source, record=k)
    scan = str(_field(rec, "scan", k, source))
    path = _field(rec, "path", k, source)
    if not (isinstance(path, list) and path and set(map(type, path)) == {str}):
        raise DataFormatError(f"'path' is {path!r}, not a non-empty list of viewpoint ids", source=source, record=k)
    instructions = _field(rec, "instructions", k, source)
    if not isinstance(instructions, list):
        raise DataFormatError("'instructions' is not a list", source=source, record=k)
    obj_id: str | None = None
    if task == "reverie":
        assert objects is not None  # checked by parse_annotations
        obj_id = str(_field(rec, "objId", k, source))
        base = str(rec["id"]) if "id" in rec else f"{_field(rec, 'path_id', k, source)}_{obj_id}"
        goals = objects.viewpoints_seeing(scan, obj_id)
        if not goals:
            raise DataFormatError(
                f"object {obj_id} of scan {scan} is visible from no viewpoint in "
                f"{objects.source or 'the objects file'}",
                source=source,
                record=k,
                fix="use the objects file that matches these annotations",
            )
    else:
        base = str(_field(rec, "path_id", k, source))
        goals = (path[-1],)
    distance = rec.get("distance")
    steps, heading = tuple(path), float(rec.get("heading", 0.0))
    length = float(distance) if isinstance(distance, int | float) else None
    return [
        Episode(f"{base}_{j}", scan, steps, str(text), heading, task, goals, obj_id, length)
        for j, text in enumerate(instructions)
    ]


_NUMBERS = frozenset({int, float})
_FIRST, _SECOND, _THIRD = itemgetter(0), itemgetter(1), itemgetter(2)


def _official(raw: list[Any]) -> tuple[str, ...] | None:
    """The viewpoints of a trajectory in the two plain formats, checked in C loops; None for anything else.

    ``[[viewpoint, heading, elevation], ...]`` or ``[viewpoint, ...]``; every other shape (and every
    error) goes through :func:`parse_trajectory`'s step-by-step reading.
    """
    kinds = set(map(type, raw))
    if kinds == {str}:
        return tuple(raw)
    if kinds != {list} or set(map(len, raw)) != {3}:
        return None
    ids = tuple(map(_FIRST, raw))
    if (
        set(map(type, ids)) == {str}
        and set(map(type, map(_SECOND, raw))) | set(map(type, map(_THIRD, raw))) <= _NUMBERS
    ):
        return ids
    return None


def parse_trajectory(raw: object, *, instr_id: str, source: str | None = None) -> tuple[str, ...]:
    """Viewpoint ids of a trajectory in any of the field's formats.

    Accepted: ``[[viewpoint, heading, elevation], ...]`` (official), ``[viewpoint, ...]``, and
    ``[[viewpoint], ...]`` or ``[[vp1, vp2], [vp3], ...]`` (DUET, one list per action, flattened).

    Raises:
        PredictionError: Naming the instr_id and the bad step.
    """
    if not isinstance(raw, list) or not raw:
        raise PredictionError("'trajectory' must be a non-empty list", source=source, instr_id=instr_id)
    fast = _official(raw)
    if fast is not None:
        return fast
    out: list[str] = []
    for step, item in enumerate(raw):
        if isinstance(item, str):
            out.append(item)
        elif isinstance(item, list) and item and isinstance(item[0], str):
            if len(item) > 1 and all(isinstance(x, int | float) for x in item[1:]):
                out.append(item[0])  # [viewpoint, heading, elevation]
            elif all(isinstance(x, str) for x in item):
                out.extend(item)  # DUET: the viewpoints one action passed through
            else:
                raise PredictionError(
                    f"step {item!r} mixes ids and other values", source=source, instr_id=instr_id, step=step
                )
        else:
            raise PredictionError(
                f"step {item!r} is not a viewpoint id or [viewpoint, heading, elevation]",
                source=source,
                instr_id=instr_id,
                step=step,
            )
    return tuple(out)


def load_predictions(path: str | Path) -> list[Prediction]:
    """Load a predictions file: ``[{"instr_id", "trajectory", "pred_objid"?}, ...]``."""
    return parse_predictions(read_json(path, what="predictions file"), source=str(path))


def parse_predictions(records: object, source: str | None = None) -> list[Prediction]:
    """Predictions from parsed JSON; duplicate instr_ids are an error (one answer per instruction)."""
    if not isinstance(records, list):
        raise PredictionError("expected a JSON array of {instr_id, trajectory} objects", source=source)
    with paused_gc():
        return _predictions(records, source)


def _predictions(records: list[Any], source: str | None) -> list[Prediction]:
    seen: set[str] = set()
    out = []
    trajectories = _official_all(records)
    for k, rec in enumerate(records):
        if not isinstance(rec, dict) or "instr_id" not in rec or "trajectory" not in rec:
            raise DataFormatError("each prediction needs 'instr_id' and 'trajectory'", source=source, record=k)
        instr_id = str(rec["instr_id"])
        if instr_id in seen:
            raise PredictionError(
                "appears twice", source=source, instr_id=instr_id, fix="keep one prediction per instruction"
            )
        seen.add(instr_id)
        objid = rec.get("pred_objid")
        trajectory = trajectories[k] if trajectories is not None else None
        if trajectory is None:
            trajectory = parse_trajectory(rec["trajectory"], instr_id=instr_id, source=source)
        out.append(Prediction(instr_id, trajectory, str(objid) if objid is not None else None))
    return out


def _official_all(records: list[Any]) -> list[tuple[str, ...]] | None:
    """Every record's trajectory at once when all are ``[[viewpoint, heading, elevation], ...]`` (C loops)."""
    try:
        raws = [rec["trajectory"] for rec in records]
    except (TypeError, KeyError, IndexError):
        return None
    if not raws or set(map(type, raws)) != {list} or not all(raws):
        return None
    steps = list(chain.from_iterable(raws))
    if set(map(type, steps)) != {list} or set(map(len, steps)) != {3}:
        return None
    ids = list(map(_FIRST, steps))
    if (
        set(map(type, ids)) != {str}
        or not set(map(type, map(_SECOND, steps))) | set(map(type, map(_THIRD, steps))) <= _NUMBERS
    ):
        return None
    ends = list(accumulate(map(len, raws)))
    return [tuple(ids[a:b]) for a, b in zip([0, *ends[:-1]], ends, strict=True)]


class PendingPredictions:
    """A predictions file being read in a forked process while this one does other work (``kgnav eval``).

    :meth:`result` returns what :func:`load_predictions` would. The child sends the parsed predictions back
    packed (their viewpoint ids as one string); where ``fork`` is unavailable, or the child meets anything
    unusual (a bad file included), the file is read here instead, so errors are the same either way.
    """

    def __init__(self, path: str | Path) -> None:
        import multiprocessing as mp

        self.path = Path(path)
        self._pool: Any = None
        self._future: Any = None
        if "fork" in mp.get_all_start_methods():
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(1, mp_context=mp.get_context("fork"))
            self._future = self._pool.submit(_packed_predictions, str(self.path))

    def result(self) -> list[Prediction]:
        """The predictions (waits for the child)."""
        packed = None
        if self._future is not None:
            try:
                packed = self._future.result()
            finally:
                self._pool.shutdown()
                self._future = None
        if packed is None:
            return load_predictions(self.path)
        ids, objids, joined, lengths = packed
        with paused_gc():
            steps = joined.split("\n") if joined else []
            ends = list(accumulate(lengths))
            starts = [0, *ends[:-1]] if ends else []
            return [Prediction(i, tuple(steps[a:b]), o) for i, o, a, b in zip(ids, objids, starts, ends, strict=True)]


def _packed_predictions(path: str) -> tuple[list[str], list[str | None], str, list[int]] | None:
    """Read and check a predictions file; pack it for the trip back (None: let the caller read it)."""
    try:
        preds = load_predictions(path)
    except Exception:  # the caller reads the file again and raises the typed error there
        return None
    steps = [v for p in preds for v in p.trajectory]
    if any("\n" in v for v in steps):
        return None
    return (
        [p.instr_id for p in preds],
        [p.pred_objid for p in preds],
        "\n".join(steps),
        [len(p.trajectory) for p in preds],
    )
