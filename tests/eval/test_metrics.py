"""Every metric on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kgnav.eval import metrics as M

# a path graph 0 - 1 - 2 - 3 with edges 1 m, 2 m, 3 m
DIST = np.array([[0, 1, 3, 6], [1, 0, 2, 5], [3, 2, 0, 3], [6, 5, 3, 0]], dtype=float)


def test_success_boundary_is_strict() -> None:
    assert M.success(2.999999) == 1.0
    assert M.success(3.0) == 0.0
    assert M.navigation_error(DIST, [0, 1], goal=3) == 5.0
    assert M.success(M.navigation_error(DIST, [0, 2], goal=3)) == 0.0  # exactly 3.0 m


def test_oracle_success() -> None:
    assert M.oracle_error(DIST, [0, 2, 0], goal=3) == 3.0
    assert M.oracle_success(DIST, [0, 2, 0], goal=3) == 0.0
    assert M.oracle_success(DIST, [0, 1, 2, 1], goal=2) == 1.0


def test_trajectory_length_with_revisits() -> None:
    assert M.trajectory_length(DIST, [0, 1, 1, 2, 1, 0]) == 1 + 2 + 2 + 1
    assert M.trajectory_length(DIST, [2]) == 0.0


def test_spl_official_and_duet() -> None:
    assert M.spl(1.0, shortest=6.0, length=8.0) == pytest.approx(0.75)
    assert M.spl(1.0, shortest=6.0, length=4.0) == 1.0  # max(TL, d) caps at 1
    assert M.spl(0.0, shortest=6.0, length=6.0) == 0.0
    assert M.spl(1.0, shortest=0.0, length=0.0) == 1.0
    assert M.spl_duet(1.0, gt_length=0.0, length=0.0) == 0.0  # 0 / max(0, 0, 0.01)
    assert M.spl_duet(1.0, gt_length=5.0, length=10.0) == 0.5


def test_dtw_hand_computed() -> None:
    # P = [0, 1, 3], R = [0, 2, 3]: costs d(0,0)=0, then best alignment 1->2 (2), 3->3 (0)
    assert M.dtw(DIST, [0, 1, 3], [0, 2, 3]) == 2.0
    assert M.ndtw(DIST, [0, 1, 3], [0, 2, 3]) == pytest.approx(math.exp(-2.0 / 9.0))
    assert M.ndtw(DIST, [0, 1, 2], [0, 1, 2]) == 1.0
    # revisiting: P = [0, 1, 0, 1, 2] vs R = [0, 1, 2]: extra 0 aligned to r=1 costs 1
    assert M.dtw(DIST, [0, 1, 0, 1, 2], [0, 1, 2]) == 1.0
    assert M.sdtw(0.0, 0.9) == 0.0


def test_cls_hand_computed() -> None:
    # identical paths: coverage 1, length score 1
    assert M.cls(DIST, [0, 1, 2], [0, 1, 2]) == pytest.approx(1.0)
    # P = [0, 1] vs R = [0, 1, 2]: coverage = (1 + 1 + e^{-2/3}) / 3; PL(R) = 3, PL(P) = 1
    pc = (2 + math.exp(-2 / 3)) / 3
    epl = pc * 3
    assert M.cls(DIST, [0, 1], [0, 1, 2]) == pytest.approx(pc * epl / (epl + abs(epl - 1)))


def test_reverie_metrics() -> None:
    assert M.reverie_success(2, [2, 3]) == 1.0
    assert M.reverie_success(1, [2, 3]) == 0.0
    assert M.reverie_oracle_success([0, 3, 1], [2, 3]) == 1.0
    assert M.rgs("66", 66) == 1.0
    assert M.rgs(None, 66) == 0.0
    assert M.room_success("kitchen", "kitchen") == 1.0
    assert M.room_success(None, "kitchen") == 0.0


def test_soft_spl() -> None:
    assert M.soft_spl(final_distance=0.0, start_distance=4.0, length=8.0) == 0.5
    assert M.soft_spl(final_distance=2.0, start_distance=4.0, length=4.0) == 0.5
    assert M.soft_spl(final_distance=9.0, start_distance=4.0, length=4.0) == 0.0


def test_grid_metrics() -> None:
    assert M.grid_success((5, 5), (8, 2), stopped=True) == 1.0
    assert M.grid_success((5, 5), (9, 5), stopped=True) == 0.0
    assert M.grid_success((5, 5), (5, 5), stopped=False) == 0.0
    assert M.path_ratio([10, 6, 99], [5, 6, 3], [1, 1, 0]) == pytest.approx(1.5)
    assert math.isnan(M.path_ratio([1], [1], [0]))
    assert M.all_pairs_success_rate([1, 0, 1, 1]) == 0.75


def test_every_metric_declares_itself() -> None:
    for key, spec in M.METRICS.items():
        assert spec.key == key and spec.low < spec.high and spec.unit in {"fraction", "m", "ratio"}
        assert spec.source
