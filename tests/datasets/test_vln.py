"""Annotation and prediction formats."""

from __future__ import annotations

import pytest

from kgnav.datasets.vln import ObjectIndex, parse_annotations, parse_predictions, parse_trajectory
from kgnav.errors import ConfigError, DataFormatError, PredictionError


def test_trajectory_formats_agree() -> None:
    official = [["a", 0.1, 0.0], ["b", 0.2, 0.0]]
    plain = ["a", "b"]
    duet = [["a"], ["b"]]
    segments = [["a", "b"]]
    assert {parse_trajectory(t, instr_id="x") for t in (official, plain, duet, segments)} == {("a", "b")}


@pytest.mark.parametrize("bad", [[], "ab", [1, 2], [["a", "b", 1.0]], [[]]])
def test_bad_trajectory(bad: object) -> None:
    with pytest.raises(PredictionError, match="instr_id 'x'"):
        parse_trajectory(bad, instr_id="x")


def test_predictions() -> None:
    preds = parse_predictions([{"instr_id": "1_0", "trajectory": ["a"], "pred_objid": 5}])
    assert preds[0].pred_objid == "5"
    with pytest.raises(PredictionError, match="appears twice"):
        parse_predictions([{"instr_id": "1_0", "trajectory": ["a"]}] * 2)
    with pytest.raises(DataFormatError, match="record 0"):
        parse_predictions([{"trajectory": ["a"]}])


def test_reverie_detection_and_goals() -> None:
    objects = ObjectIndex({"s": {"v1": [[5, "lamp", 3]], "v2": [[5, "lamp", 1], [6, "bed", 2]]}})
    eps = parse_annotations(
        [{"id": "9_5", "scan": "s", "path_id": 9, "objId": 5, "path": ["v0", "v1"], "instructions": ["find the lamp"]}],
        objects=objects,
    )
    assert eps[0].task == "reverie" and eps[0].instr_id == "9_5_0"
    assert set(eps[0].goal_viewpoints) == {"v1", "v2"}
    with pytest.raises(ConfigError, match="--objects"):
        parse_annotations([{"id": "9_5", "scan": "s", "objId": 5, "path": ["v0"], "instructions": []}])
    with pytest.raises(DataFormatError, match="record 0.*missing field 'scan'"):
        parse_annotations([{"path_id": 1, "path": ["a"], "instructions": []}])
