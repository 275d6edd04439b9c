"""The field's navigation metrics, in one module, with their official definitions.

Every function here is the scalar reference definition, written to be read and checked against its
source; :mod:`kgnav.eval.scoring` computes the same numbers batched over many episodes and is tested
against these. Paths are sequences of dense node indices into a distance matrix ``dist`` (a
:attr:`kgnav.graph.NavGraph.distances`); distances are metres.

Sources:
    - R2R: Anderson et al., "Vision-and-Language Navigation", CVPR 2018, and the Matterport3D
      simulator's ``tasks/R2R/eval.py`` (NE, SR with a 3.0 m margin, OSR, TL, SPL).
    - SPL: Anderson et al., "On Evaluation of Embodied Navigation Agents", 2018, eq. (1).
    - DUET (Chen et al., CVPR 2022) ``r2r/eval_utils.py``: SPL over the ground-truth path length with a
      0.01 m floor; nDTW / SDTW / CLS implemented as there.
    - nDTW, SDTW: Ilharco et al., "General Evaluation for Instruction Conditioned Navigation using
      Dynamic Time Warping", 2019, eq. (3)-(4).
    - CLS: Jain et al., "Stay on the Path: Instruction Fidelity in Vision-and-Language Navigation",
      ACL 2019, eq. (2)-(4).
    - REVERIE: Qi et al., CVPR 2020 (success = stop where the target object is visible; RGS, RGSPL).
    - SoftSPL: Datta et al., "Integrating Egocentric Localization for More Realistic Point-Goal
      Navigation Agents", CoRL 2020 (as in habitat-lab's ``SoftSPL`` measure).
    - RSR (room success rate): Zhu et al., "Vision-Language Navigation with Self-Supervised Auxiliary
      Reasoning Tasks"/ASKNAV-style tasks: the agent stops in the goal room.
    - OSR / PR on grid worlds: SF-ODNav, Sec. IV-A (all-pairs overall success rate, success when
      |dx| <= 3 and |dy| <= 3 cells after "stay") and IV-B (path ratio to the A* optimum).

Examples:
    >>> import numpy as np
    >>> dist = np.array([[0, 2, 5], [2, 0, 3], [5, 3, 0.]])
    >>> success(navigation_error(dist, [0, 1], goal=2))  # NE = 3.0 is not < 3.0
    0.0
    >>> round(spl(1.0, shortest=5.0, length=6.0), 4)
    0.8333
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kgnav.contract import EpisodeRecord

__all__ = [
    "METRICS",
    "SUCCESS_DISTANCE",
    "MetricSpec",
    "all_pairs_success_rate",
    "cls",
    "confusion",
    "dtw",
    "episode_metrics",
    "grid_success",
    "navigation_error",
    "ndtw",
    "oracle_error",
    "oracle_success",
    "path_ratio",
    "reverie_oracle_success",
    "reverie_success",
    "rgs",
    "room_success",
    "sdtw",
    "segmentation_scores",
    "soft_spl",
    "spl",
    "spl_duet",
    "success",
    "trajectory_length",
]

SUCCESS_DISTANCE = 3.0
"""R2R's success margin in metres (Anderson et al. 2018, Sec. 5; ``error_margin = 3.0`` in eval.py)."""

SPL_FLOOR = 0.01
"""DUET's floor on the SPL denominator (``max(traj_length, gt_length, 0.01)``)."""

GRID_SUCCESS_CELLS = 3
"""SF-ODNav Sec. IV-A: success when both |dx| and |dy| to the goal are at most 3 cells."""

Dist = NDArray[np.float64]


@dataclass(frozen=True)
class MetricSpec:
    """What a metric is: its key, display name, direction, range and unit."""

    key: str
    name: str
    higher_is_better: bool
    low: float
    high: float
    unit: str  # "fraction" (shown as %), "m", or "ratio"
    source: str


_INF = float("inf")
METRICS: dict[str, MetricSpec] = {
    spec.key: spec
    for spec in [
        MetricSpec("ne", "NE", False, 0.0, _INF, "m", "R2R eval.py: distance from final viewpoint to goal"),
        MetricSpec("sr", "SR", True, 0.0, 1.0, "fraction", "R2R: NE < 3.0 m; REVERIE: goal object visible"),
        MetricSpec("osr", "OSR", True, 0.0, 1.0, "fraction", "R2R eval.py: oracle success"),
        MetricSpec("tl", "TL", False, 0.0, _INF, "m", "R2R eval.py: trajectory length"),
        MetricSpec("spl", "SPL", True, 0.0, 1.0, "fraction", "Anderson et al. 2018 eq. (1)"),
        MetricSpec("ndtw", "nDTW", True, 0.0, 1.0, "fraction", "Ilharco et al. 2019 eq. (3)"),
        MetricSpec("sdtw", "SDTW", True, 0.0, 1.0, "fraction", "Ilharco et al. 2019 eq. (4)"),
        MetricSpec("cls", "CLS", True, 0.0, 1.0, "fraction", "Jain et al. 2019 eq. (4)"),
        MetricSpec("rgs", "RGS", True, 0.0, 1.0, "fraction", "REVERIE: remote grounding success"),
        MetricSpec("rgspl", "RGSPL", True, 0.0, 1.0, "fraction", "REVERIE: RGS weighted by path length"),
        MetricSpec("rsr", "RSR", True, 0.0, 1.0, "fraction", "stop inside the goal room"),
        MetricSpec("soft_spl", "SoftSPL", True, 0.0, 1.0, "fraction", "Datta et al. 2020"),
        MetricSpec("grid_osr", "OSR (grid)", True, 0.0, 1.0, "fraction", "SF-ODNav Sec. IV-A"),
        MetricSpec("path_ratio", "PR", False, 0.0, _INF, "ratio", "SF-ODNav Sec. IV-B"),
    ]
}


def navigation_error(dist: Dist, path: Sequence[int], goal: int) -> float:
    """NE: shortest-path distance from the final node of ``path`` to ``goal`` (R2R eval.py)."""
    return float(dist[path[-1], goal])


def oracle_error(dist: Dist, path: Sequence[int], goal: int) -> float:
    """Smallest distance to ``goal`` over every node of ``path`` (R2R eval.py ``oracle_errors``)."""
    return float(np.min(dist[np.asarray(path), goal]))


def success(nav_error: float, margin: float = SUCCESS_DISTANCE) -> float:
    """SR for one episode: 1 when ``nav_error < margin`` (strictly), else 0."""
    return float(nav_error < margin)


def oracle_success(dist: Dist, path: Sequence[int], goal: int, margin: float = SUCCESS_DISTANCE) -> float:
    """OSR for one episode: some node of the path lies strictly within ``margin`` of the goal."""
    return success(oracle_error(dist, path, goal), margin)


def trajectory_length(dist: Dist, path: Sequence[int] | NDArray[np.int64]) -> float:
    """TL: the sum of ``dist[a, b]`` over consecutive nodes; a repeated node adds nothing.

    The official evaluator adds ``distances[prev][curr]`` after checking that distinct consecutive
    viewpoints share an edge; :class:`kgnav.eval.scoring.Scorer` performs that check (an error, not a
    silent jump). On Euclidean-weighted graphs the distance between adjacent nodes is the edge length.
    """
    p = np.asarray(path)
    return float(np.sum(dist[p[:-1], p[1:]])) if p.size > 1 else 0.0


def spl(succ: float, shortest: float, length: float) -> float:
    """SPL = S · ℓ / max(p, ℓ) (Anderson et al. 2018, eq. 1), ℓ = d(start, goal), p = TL.

    As the official R2R evaluator: ``sp / max(length, sp)`` for a success, else 0. A success with
    ``ℓ = p = 0`` (start on the goal, no move) scores 1.
    """
    denominator = max(length, shortest)
    return succ * (shortest / denominator if denominator > 0 else 1.0)


def spl_duet(succ: float, gt_length: float, length: float) -> float:
    """DUET's SPL: S · L_gt / max(TL, L_gt, 0.01), L_gt = the ground-truth path's length."""
    return succ * gt_length / max(length, gt_length, SPL_FLOOR)


def dtw(dist: Dist, pred: Sequence[int], ref: Sequence[int]) -> float:
    """Dynamic time warping cost between two node sequences, with ``dist`` as the ground cost.

    ``DTW[i][j] = d(p_i, r_j) + min(DTW[i-1][j], DTW[i][j-1], DTW[i-1][j-1])``, ``DTW[0][0] = 0``
    (Ilharco et al. 2019, eq. 2).
    """
    n, m = len(pred), len(ref)
    table = np.full((n + 1, m + 1), np.inf)
    table[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            best = min(table[i - 1, j], table[i, j - 1], table[i - 1, j - 1])
            table[i, j] = dist[pred[i - 1], ref[j - 1]] + best
    return float(table[n, m])


def ndtw(dist: Dist, pred: Sequence[int], ref: Sequence[int], margin: float = SUCCESS_DISTANCE) -> float:
    """NDTW = exp(−DTW(R, Q) / (d_th · |R|)) (Ilharco et al. 2019, eq. 3), d_th = 3.0 m."""
    return float(np.exp(-dtw(dist, pred, ref) / (margin * len(ref))))


def sdtw(succ: float, ndtw_value: float) -> float:
    """SDTW = SR · nDTW (Ilharco et al. 2019, eq. 4)."""
    return succ * ndtw_value


def cls(dist: Dist, pred: Sequence[int], ref: Sequence[int], margin: float = SUCCESS_DISTANCE) -> float:
    """Coverage weighted by Length Score (Jain et al. 2019, eq. 2-4).

    PC = mean over r in R of exp(−d(r, P) / d_th); EPL = PC · PL(R);
    LS = EPL / (EPL + |EPL − PL(P)|); CLS = PC · LS. ``d_th`` = 3.0 m; PL sums consecutive distances.
    """
    p, r = np.asarray(pred), np.asarray(ref)
    coverage = float(np.mean(np.exp(-np.min(dist[np.ix_(r, p)], axis=1) / margin)))
    expected = coverage * trajectory_length(dist, r)
    denominator = expected + abs(expected - trajectory_length(dist, p))
    length_score = expected / denominator if denominator > 0 else 1.0
    return coverage * length_score


def reverie_success(final: int, goal_nodes: Iterable[int]) -> float:
    """REVERIE success: the agent stops at a viewpoint from which the target object is visible."""
    return float(final in set(goal_nodes))


def reverie_oracle_success(path: Sequence[int], goal_nodes: Iterable[int]) -> float:
    """REVERIE oracle success: some viewpoint of the path sees the target object."""
    goals = set(goal_nodes)
    return float(any(v in goals for v in path))


def rgs(pred_objid: object, gt_objid: object) -> float:
    """Remote grounding success: the object the agent names is the target (ids compared as text)."""
    return float(pred_objid is not None and str(pred_objid) == str(gt_objid))


def room_success(final_room: object, goal_room: object) -> float:
    """RSR for one episode: the final viewpoint's room label equals the goal room's."""
    return float(final_room is not None and final_room == goal_room)


def soft_spl(final_distance: float, start_distance: float, length: float) -> float:
    """SoftSPL = max(0, 1 − d_T / d_0) · d_0 / max(d_0, p) (habitat-lab ``SoftSPL``)."""
    if start_distance <= 0:
        return 1.0
    soft = max(0.0, 1.0 - final_distance / start_distance)
    return soft * start_distance / max(start_distance, length)


def grid_success(
    final_cell: tuple[int, int], goal_cell: tuple[int, int], stopped: bool, radius: int = GRID_SUCCESS_CELLS
) -> float:
    """SF-ODNav success (Sec. IV-A): the agent chose "stay" within ``radius`` cells in x and in y."""
    dr, dc = abs(final_cell[0] - goal_cell[0]), abs(final_cell[1] - goal_cell[1])
    return float(stopped and dr <= radius and dc <= radius)


def path_ratio(lengths: Sequence[float], optimal: Sequence[float], successes: Sequence[float]) -> float:
    """SF-ODNav PR (Sec. IV-B): mean of actual / A* path length over successful tasks (``nan`` if none)."""
    ratios = [a / o for a, o, s in zip(lengths, optimal, successes, strict=True) if s and o > 0]
    return float(np.mean(ratios)) if ratios else float("nan")


def all_pairs_success_rate(successes: Sequence[float]) -> float:
    """SF-ODNav OSR (Sec. IV-A): successful (start, goal) pairs over all pairs."""
    return float(np.mean(successes)) if len(successes) else float("nan")


def episode_metrics(record: EpisodeRecord) -> dict[str, float]:
    """One episode's metrics from its :class:`~kgnav.contract.EpisodeRecord` (the final ``info["episode"]``).

    Graph tasks: TL, NE, SR, SPL, OSR and steps, plus RGS / RGSPL where stopping names an object (REVERIE,
    houses) and RSR on ASKNAV. SR counts where the episode finished (stopped or at its step limit), as the
    official evaluators score the final viewpoint of every trajectory. Grid worlds: SR (SF-ODNav Sec. IV-A:
    "stay" within 3 cells), SR over the episodes that start farther than that (``sr_far``; ``nan`` for a
    start inside the goal's cells, where "stay" at once succeeds), steps, invalid actions and the path ratio:
    moves (the final "stay" not counted) over the A* optimum (``nan`` on failure).

    Examples:
        >>> import numpy as np
        >>> r = EpisodeRecord("r2r", "1_0", "scan", None, ("a", "b"), (0, 1), (2.0,), (5.0, 1.0), (False, True),
        ...                   3.0, 1, True, True)
        >>> m = episode_metrics(r)
        >>> m["sr"], m["tl"], round(m["spl"], 3), m["osr"]
        (1.0, 2.0, 1.0, 1.0)
    """
    succ = float(record.finished and record.at_goal[-1])
    if record.kind == "grid":
        moves = record.steps - int(record.stopped)  # the final "stay" is no move (SF-ODNav Sec. IV-B)
        ratio = moves / record.optimal_steps if succ and record.optimal_steps else float("nan")
        far = float(succ) if not record.at_goal[0] else float("nan")  # SR over starts outside the goal's 3 cells
        return {
            "sr": succ,
            "sr_far": far,
            "steps": float(record.steps),
            "invalid": float(record.invalid),
            "path_ratio": ratio,
        }
    tl = float(np.sum(np.asarray(record.hop_lengths))) if len(record.nodes) > 1 else 0.0
    out = {
        "tl": tl,
        "ne": float(record.goal_distances[-1] if record.final_error is None else record.final_error),
        "sr": succ,
        "spl": spl(succ, record.shortest, tl),
        "osr": float(any(record.at_goal)),
        "steps": float(record.steps),
    }
    if record.kind in ("reverie", "house"):
        out["rgs"] = rgs(record.pred_objid, record.target_objid)
        out["rgspl"] = spl(out["rgs"], record.shortest, tl)
    if record.kind == "asknav" and record.final_room is not None:
        out["rsr"] = room_success(record.final_room, record.target_room)
    return out


def confusion(
    pred: NDArray[np.integer], target: NDArray[np.integer], classes: int, mask: NDArray[np.bool_] | None = None
) -> NDArray[np.int64]:
    """``(classes, classes)`` counts of (true, predicted) label pairs over the cells ``mask`` keeps.

    Cells whose target lies outside ``0 .. classes − 1`` (an ignore value) are left out.
    """
    t, p = np.asarray(target).ravel(), np.asarray(pred).ravel()
    keep = t < classes
    if mask is not None:
        keep &= np.asarray(mask).ravel()
    out: NDArray[np.int64] = np.bincount(
        t[keep].astype(np.int64) * classes + np.clip(p[keep], 0, classes - 1).astype(np.int64),
        minlength=classes * classes,
    ).reshape(classes, classes)
    return out


def segmentation_scores(counts: NDArray[np.int64]) -> dict[str, float | list[float]]:
    """Pixel accuracy, mean IoU over the classes present (in truth or prediction) and per-class IoU.

    IoU_c = TP_c / (TP_c + FP_c + FN_c) from a dataset-wide :func:`confusion` (the semantic-segmentation
    convention, as SSCNav reports completion); a class neither true nor predicted anywhere is ``nan``
    and left out of the mean.

    Examples:
        >>> import numpy as np
        >>> s = segmentation_scores(confusion(np.array([0, 0, 1, 1]), np.array([0, 1, 1, 1]), 3))
        >>> s["accuracy"], round(s["miou"], 3)
        (0.75, 0.583)
    """
    tp = np.diag(counts).astype(np.float64)
    union = counts.sum(0) + counts.sum(1) - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, tp / union, np.nan)
    total = counts.sum()
    return {
        "accuracy": float(tp.sum() / total) if total else float("nan"),
        "miou": float(np.nanmean(iou)) if np.isfinite(iou).any() else float("nan"),
        "iou": [float(v) for v in iou],
    }
