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


def test_reverie_goals_need_a_visible_view() -> None:
    """The official evaluators skip objects with an empty ``visible_pos``: 0 views is not a goal, not seen."""
    data = {"s": {"v1": [[5, "lamp", 0]], "v2": [[5, "lamp", 2], [6, "bed", 0]]}}
    objects = ObjectIndex(data)
    eps = parse_annotations(
        [{"id": "9_5", "scan": "s", "objId": 5, "path": ["v0", "v2"], "instructions": ["find the lamp"]}],
        objects=objects,
    )
    assert eps[0].goal_viewpoints == ("v2",)
    assert objects.objects_at("s", "v1") == [] and [o for o, _, _ in objects.objects_at("s", "v2")] == ["5"]
    assert objects.hidden == 2
    assert set(ObjectIndex(data, min_views=0).viewpoints_seeing("s", "5")) == {"v1", "v2"}  # the old reading


def test_reverie_zero_view_viewpoints_are_no_goals_on_real_data(vln_dir) -> None:  # type: ignore[no-untyped-def]
    import json

    from kgnav.datasets.vln import load_annotations, load_objects

    path = vln_dir / "REVERIE_objects_by_viewpoint.json"
    raw = json.loads(path.read_text())
    zero = {(s, str(o), vp) for s, vps in raw.items() for vp, rows in vps.items() for o, _, n in rows if n == 0}
    eps = load_annotations(vln_dir / "REVERIE_v2_val_unseen.json", objects=load_objects(path))
    records = {e.instr_id.rsplit("_", 1)[0]: e for e in eps}  # one per annotated (path, object)
    affected = [e for e in records.values() if any((e.scan, e.obj_id, vp) in zero for vp in raw[e.scan])]
    assert (len(records), len(affected)) == (1292, 104)  # SOURCE.md: 104 of the 1,292 val_unseen targets
    for e in eps:
        assert not any((e.scan, e.obj_id, vp) in zero for vp in e.goal_viewpoints)
        assert e.path[-1] in e.goal_viewpoints  # every annotated path still ends at a goal


def test_predictions_read_in_a_second_process_equal_the_direct_read(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from kgnav.datasets.vln import PendingPredictions, load_predictions

    good = tmp_path / "good.json"
    records = [
        {"instr_id": "1_0", "trajectory": [["a", 0, 0], ["b", 1.5, 0]], "pred_objid": 7},
        {"instr_id": "2_0", "trajectory": ["c", "d"]},
        {"instr_id": "3_0", "trajectory": [["e", "f"], ["g"]]},
    ]
    good.write_text(json.dumps(records))
    assert PendingPredictions(good).result() == load_predictions(good)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([*records, {"instr_id": "1_0", "trajectory": ["a"]}]))
    with pytest.raises(PredictionError, match="appears twice"):
        PendingPredictions(bad).result()
    broken = tmp_path / "broken.json"
    broken.write_text('[{"instr_id": "1_0",\n "trajectory": [}]')
    with pytest.raises(DataFormatError, match="broken.json:2"):
        PendingPredictions(broken).result()
