"""Batched scoring of VLN trajectories on navigation graphs.

:class:`Scorer` computes, for many episodes at once, exactly the numbers that the scalar definitions in
:mod:`kgnav.metrics` give one episode at a time: trajectories of one scan are padded into an index
matrix (by repeating their last node, which adds no length and leaves minima unchanged) and every metric
becomes a few fancy-indexing operations on the scan's distance matrix; DTW runs its recurrence over the
padded table with the batch as the vector dimension.

Examples:
    >>> import numpy as np
    >>> from kgnav.graph import NavGraph
    >>> from kgnav.datasets.vln import Episode
    >>> g = NavGraph.from_edges(["a", "b", "c"], [[0, 0, 0], [2, 0, 0], [4, 0, 0]], [("a", "b"), ("b", "c")], name="s")
    >>> ep = Episode("1_0", "s", ("a", "b", "c"), "go", 0.0, "r2r", ("c",))
    >>> table = Scorer({"s": g}).score([ep], [("a", "b", "c")])
    >>> float(table["sr"][0]), float(table["tl"][0]), float(table["ndtw"][0])
    (1.0, 4.0, 1.0)
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain
from operator import attrgetter, itemgetter
from typing import TYPE_CHECKING, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from kgnav.datasets.vln import Episode, Prediction, Task
from kgnav.errors import NodeNotFound, PredictionError
from kgnav.graph.navgraph import NavGraph
from kgnav.metrics import SPL_FLOOR, SUCCESS_DISTANCE

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["EvalResult", "Scorer", "SplVariant", "evaluate", "summarize"]

SplVariant = Literal["official", "duet"]
Columns = dict[str, NDArray[np.float64]]
R2R_KEYS = ("sr", "osr", "spl", "ne", "tl", "ndtw", "sdtw", "cls")
REVERIE_KEYS = (*R2R_KEYS, "rgs", "rgspl")


class _ScanTables:
    """Per-scan lookups, built once: distances and adjacency with self loops."""

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self.dist = graph.distances
        adjacency = graph.adjacency.toarray() > 0
        np.fill_diagonal(adjacency, True)
        self.adjacent = adjacency


@dataclass
class Scorer:
    """Scores trajectories against episodes on their scans' graphs.

    Args:
        scans: Scan id -> graph (a :class:`kgnav.graph.MatterportScans` loads them lazily).
        spl_variant: ``"official"`` (R2R evaluator: S · d(start, goal) / max(TL, d(start, goal))) or
            ``"duet"`` (S · L_gt / max(TL, L_gt, 0.01), L_gt the ground-truth path length).
        margin: Success distance in metres (3.0, R2R).
        source: Predictions file name for error messages.
    """

    scans: Mapping[str, NavGraph]
    spl_variant: SplVariant = "official"
    margin: float = SUCCESS_DISTANCE
    source: str | None = None
    _tables: dict[str, _ScanTables] = field(default_factory=dict, repr=False)

    def _scan(self, scan: str) -> _ScanTables:
        tables = self._tables.get(scan)
        if tables is None:
            if scan not in self.scans:
                raise NodeNotFound(scan, where="the connectivity folder", fix="pass the folder holding this scan")
            tables = self._tables[scan] = _ScanTables(self.scans[scan])
        return tables

    def score(
        self,
        episodes: Sequence[Episode],
        trajectories: Sequence[Sequence[str]],
        pred_objids: Sequence[str | None] | None = None,
    ) -> Columns:
        """Per-episode metrics, one array per metric aligned with ``episodes``.

        Raises:
            PredictionError: A trajectory names an unknown viewpoint, does not start at the episode's
                start, or steps between non-adjacent viewpoints (naming the instr_id and step).
        """
        n = len(episodes)
        keys = REVERIE_KEYS if "reverie" in set(map(_TASK, episodes)) else R2R_KEYS
        out: Columns = {k: np.zeros(n) for k in (*keys, "steps")}
        groups: dict[str, list[int]] = defaultdict(list)
        for i, scan in enumerate(map(_SCAN, episodes)):
            groups[scan].append(i)
        for scan, rows in groups.items():
            take = _take(rows)
            values = self._score_scan(
                self._scan(scan),
                take(episodes),
                take(trajectories),
                take(pred_objids) if pred_objids is not None else [None] * len(rows),
            )
            at = np.asarray(rows)  # converted once for the scan's columns
            for key, column in values.items():
                if key in out:
                    out[key][at] = column
        return out

    # ------------------------------------------------------------------ one scan, batched
    def _score_scan(
        self,
        tables: _ScanTables,
        episodes: Sequence[Episode],
        trajectories: Sequence[Sequence[str]],
        objids: Sequence[str | None],
    ) -> Columns:
        dist, graph = tables.dist, tables.graph
        pred, pred_len = self._pad(graph, trajectories, episodes, is_reference=False)
        ref, ref_len = self._pad(graph, list(map(_PATH, episodes)), episodes, is_reference=True)
        self._check_moves(tables, pred, pred_len, episodes, ref[:, 0])
        rows = np.arange(len(episodes))
        final = pred[rows, pred_len - 1]
        goal = ref[rows, ref_len - 1]
        tl: NDArray[np.float64] = dist[pred[:, :-1], pred[:, 1:]].sum(axis=1)
        gt_len = dist[ref[:, :-1], ref[:, 1:]].sum(axis=1)
        ne: NDArray[np.float64] = dist[final, goal]
        sr: NDArray[np.float64]
        osr: NDArray[np.float64]
        if episodes[0].task == "reverie":
            goal_mask = np.zeros((len(episodes), graph.num_nodes), dtype=bool)
            for b, ep in enumerate(episodes):
                goal_mask[b, [graph.index_of[v] for v in ep.goal_viewpoints if v in graph.index_of]] = True
            sr = goal_mask[rows, final].astype(np.float64)
            osr = np.asarray(goal_mask[rows[:, None], pred].any(axis=1), dtype=np.float64)
        else:
            sr = (ne < self.margin).astype(np.float64)
            osr = (dist[pred, goal[:, None]].min(axis=1) < self.margin).astype(np.float64)
        weight = self._spl_weight(dist[ref[:, 0], goal], gt_len, tl)
        cost = dist[pred.T[:, None, :], ref.T[None, :, :]]  # (Lp, Lr, B): each cell's batch contiguous
        ndtw = np.exp(-_batched_dtw(cost, pred_len, ref_len) / (self.margin * ref_len))
        cls = _batched_cls(cost, ref_len, gt_len, tl, self.margin)
        values: Columns = {
            "ne": ne,
            "sr": sr,
            "osr": osr,
            "tl": tl,
            "spl": sr * weight,
            "ndtw": ndtw,
            "sdtw": sr * ndtw,
            "cls": cls,
            "steps": (pred_len - 1).astype(np.float64),
        }
        if episodes[0].task == "reverie":
            rgs = np.array([float(o is not None and o == e.obj_id) for o, e in zip(objids, episodes, strict=True)])
            values["rgs"], values["rgspl"] = rgs, rgs * weight
        return values

    def _spl_weight(
        self, shortest: NDArray[np.float64], gt_len: NDArray[np.float64], tl: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        if self.spl_variant == "duet":
            return gt_len / np.maximum(np.maximum(tl, gt_len), SPL_FLOOR)
        denominator = np.maximum(tl, shortest)
        safe = np.where(denominator > 0, denominator, 1.0)
        return np.where(denominator > 0, shortest / safe, 1.0)

    def _pad(
        self,
        graph: NavGraph,
        paths: Sequence[Sequence[str]],
        episodes: Sequence[Episode],
        *,
        is_reference: bool,
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``(B, L)`` node indices of the paths, each padded with its last node, and the lengths."""
        if is_reference:  # an annotation's path serves several instructions: each distinct path is read once
            first: dict[Sequence[str], int] = {}
            code = np.fromiter((first.setdefault(p, len(first)) for p in paths), dtype=np.int64, count=len(paths))
            if len(first) < len(paths):
                _, owner = np.unique(code, return_index=True)  # each distinct path's first episode
                padded, lengths = self._index(graph, list(first), [episodes[i] for i in owner.tolist()], True)
                return padded[code], lengths[code]
        return self._index(graph, paths, episodes, is_reference)

    def _index(
        self, graph: NavGraph, paths: Sequence[Sequence[str]], episodes: Sequence[Episode], is_reference: bool
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        lengths = np.fromiter(map(len, paths), dtype=np.int64, count=len(paths))
        flat = list(chain.from_iterable(paths))
        try:
            idx = np.fromiter(map(graph.index_of.__getitem__, flat), dtype=np.int64, count=len(flat))
        except KeyError:
            raise self._unknown_viewpoint(graph, paths, episodes, is_reference) from None
        # padded[b, t] = path b's t-th node, its last node once the path has ended
        ends = np.cumsum(lengths)
        starts = ends - lengths
        steps = np.minimum(np.arange(int(lengths.max()))[None, :], (lengths - 1)[:, None])
        out = idx[starts[:, None] + steps]
        return out, lengths

    def _unknown_viewpoint(
        self, graph: NavGraph, paths: Sequence[Sequence[str]], episodes: Sequence[Episode], is_reference: bool
    ) -> PredictionError:
        b, step = next((b, t) for b, p in enumerate(paths) for t, v in enumerate(p) if v not in graph.index_of)
        what = "ground-truth path" if is_reference else "trajectory"
        return PredictionError(
            f"{what} viewpoint {paths[b][step]!r} is not in scan {graph.name}",
            source=None if is_reference else self.source,
            instr_id=episodes[b].instr_id,
            step=step,
            fix="use viewpoint ids of the episode's scan",
        )

    def _check_moves(
        self,
        tables: _ScanTables,
        pred: NDArray[np.int64],
        lengths: NDArray[np.int64],
        episodes: Sequence[Episode],
        starts: NDArray[np.int64],
    ) -> None:
        bad_start = np.flatnonzero(pred[:, 0] != starts)
        if bad_start.size:
            b = int(bad_start[0])
            raise PredictionError(
                f"starts at {tables.graph.ids[pred[b, 0]]!r}, not at the episode's start {episodes[b].start!r}",
                source=self.source,
                instr_id=episodes[b].instr_id,
                step=0,
                fix="trajectories must begin at the start viewpoint",
            )
        ok = tables.adjacent[pred[:, :-1], pred[:, 1:]]
        if not ok.all():
            b, t = (int(x) for x in np.argwhere(~ok)[0])
            raise PredictionError(
                f"moves from {tables.graph.ids[pred[b, t]]!r} to {tables.graph.ids[pred[b, t + 1]]!r}, which are "
                "not adjacent in the navigation graph",
                source=self.source,
                instr_id=episodes[b].instr_id,
                step=t + 1,
                fix="list every viewpoint passed through (the shortest path between the two, for a global action)",
            )


_PATH, _SCAN, _TASK, _INSTR_ID = attrgetter("path"), attrgetter("scan"), attrgetter("task"), attrgetter("instr_id")
T = TypeVar("T")


def _take(rows: list[int]) -> Callable[[Sequence[T]], list[T]]:
    """``lambda seq: [seq[i] for i in rows]``, gathered in C (``operator.itemgetter``)."""
    if len(rows) == 1:
        return lambda seq: [seq[rows[0]]]
    get = itemgetter(*rows)
    return lambda seq: list(get(seq))


def _batched_dtw(
    cost: NDArray[np.float64], pred_len: NDArray[np.int64], ref_len: NDArray[np.int64]
) -> NDArray[np.float64]:
    """DTW (Ilharco et al. 2019, eq. 2) for a batch of padded cost tables ``(Lp, Lr, B)``.

    Read at each true length: DTW[i][j] = cost[i-1][j-1] + min(DTW[i-1][j], DTW[i-1][j-1], DTW[i][j-1]), each cell one
    operation over the batch's contiguous column.
    """
    lp, lr, batch = cost.shape
    table = np.full((lp + 1, lr + 1, batch), np.inf)
    table[0, 0] = 0.0
    best = np.empty(batch)
    for i in range(1, lp + 1):
        prev, row, here = table[i - 1], table[i], cost[i - 1]
        for j in range(1, lr + 1):
            np.minimum(prev[j], prev[j - 1], out=best)
            np.minimum(best, row[j - 1], out=best)
            np.add(here[j - 1], best, out=row[j])
    out: NDArray[np.float64] = table[pred_len, ref_len, np.arange(batch)]
    return out


def _batched_cls(
    cost: NDArray[np.float64],
    ref_len: NDArray[np.int64],
    ref_length: NDArray[np.float64],
    pred_length: NDArray[np.float64],
    margin: float,
) -> NDArray[np.float64]:
    """CLS (Jain et al. 2019, eq. 2-4), batched over cost tables ``(Lp, Lr, B)``.

    Padded reference columns are masked out.
    """
    mask = np.arange(cost.shape[1])[None, :] < ref_len[:, None]
    near = np.exp(-np.ascontiguousarray(cost.min(axis=0).T) / margin)
    coverage = (near * mask).sum(axis=1) / ref_len
    expected = coverage * ref_length
    denominator = expected + np.abs(expected - pred_length)
    safe = np.where(denominator > 0, denominator, 1.0)
    out: NDArray[np.float64] = coverage * np.where(denominator > 0, expected / safe, 1.0)
    return out


@dataclass
class EvalResult:
    """What :func:`evaluate` returns.

    Attributes:
        summary: Mean of each metric (fractions in [0, 1], metres) plus ``n`` and ``missing``.
        columns: Per-episode metric arrays, aligned with ``instr_ids``.
        instr_ids: The scored instructions.
        missing: Instructions of the annotations that had no prediction.
    """

    task: Task
    summary: dict[str, float | int]
    columns: Columns
    instr_ids: list[str]
    missing: list[str]

    def to_pandas(self) -> pd.DataFrame:
        """Per-episode metrics as a DataFrame indexed by instr_id."""
        import pandas as pd

        return pd.DataFrame(self.columns, index=pd.Index(self.instr_ids, name="instr_id"))


def summarize(columns: Columns, task: Task) -> dict[str, float]:
    """Means of the task's metrics over the scored episodes."""
    keys = REVERIE_KEYS if task == "reverie" else R2R_KEYS
    return {k: float(np.mean(columns[k])) if columns[k].size else float("nan") for k in keys}


def evaluate(
    scans: Mapping[str, NavGraph],
    episodes: Sequence[Episode],
    predictions: Sequence[Prediction],
    *,
    strict: bool = False,
    spl_variant: SplVariant = "official",
    source: str | None = None,
) -> EvalResult:
    """Score predictions against the episodes they answer.

    Raises:
        PredictionError: An instr_id that no episode has; with ``strict``, an episode without a prediction.
    """
    ids = list(map(_INSTR_ID, predictions))
    by_id = dict(zip(map(_INSTR_ID, episodes), episodes))
    answered = set(ids)
    if not answered <= by_id.keys():
        unknown = next(i for i in ids if i not in by_id)  # the first in the file
        raise PredictionError(
            "is not an instruction of the annotation file",
            source=source,
            instr_id=unknown,
            fix="instr_id is '<path_id>_<k>' (R2R) or '<id>_<k>' (REVERIE)",
        )
    missing = [i for i in map(_INSTR_ID, episodes) if i not in answered]
    if strict and missing:
        raise PredictionError(
            f"{len(missing)} instructions have no prediction (first: {missing[0]!r})",
            source=source,
            fix="predict every instruction, or drop --strict",
        )
    chosen = list(map(by_id.__getitem__, ids))
    task: Task = episodes[0].task if episodes else "r2r"
    scorer = Scorer(scans, spl_variant=spl_variant, source=source)
    if chosen:
        columns = scorer.score(chosen, [p.trajectory for p in predictions], [p.pred_objid for p in predictions])
    else:
        columns = {k: np.zeros(0) for k in (*(REVERIE_KEYS if task == "reverie" else R2R_KEYS), "steps")}
    summary: dict[str, float | int] = dict(summarize(columns, task))
    summary["n"] = len(chosen)
    summary["missing"] = len(missing)
    return EvalResult(task, summary, columns, ids, missing)
