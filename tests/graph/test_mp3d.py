"""Matterport3D connectivity loading: official rules, real counts, typed errors for malformed files."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from kgnav.errors import DataFormatError, DataNotFound, NodeNotFound
from kgnav.graph import MatterportScans, load_connectivity
from kgnav.graph.mp3d import parse_connectivity


def records() -> list[dict[str, Any]]:
    def rec(i: str, x: float, inc: bool, unob: list[bool]) -> dict[str, Any]:
        return {
            "image_id": i,
            "pose": [1, 0, 0, x, 0, 1, 0, 0, 0, 0, 1, 1.5, 0, 0, 0, 1],
            "included": inc,
            "visible": unob,
            "unobstructed": unob,
            "height": 1.4,
        }

    return [
        rec("a", 0.0, True, [False, True, True]),
        rec("b", 2.0, True, [True, False, True]),
        rec("c", 3.0, False, [True, True, False]),
    ]


def test_official_rules() -> None:
    g = parse_connectivity(records(), name="toy")
    assert g.ids == ["a", "b"]  # the excluded viewpoint is dropped with its edges
    assert g.num_edges == 1
    assert g.distance("a", "b") == pytest.approx(2.0)
    np.testing.assert_allclose(g.pos[1], [2.0, 0.0, 1.5])  # pose indices 3, 7, 11
    np.testing.assert_allclose(g.attrs["height"], [1.4, 1.4])
    assert g.attrs["visible"].shape == (2, 2)
    assert g.meta["records"] == 3


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda r: r[1].update(pose=r[1]["pose"][:15]), "record 1.*16 numbers"),
        (lambda r: r[0].update(unobstructed=[False, True]), "record 0.*'unobstructed'.*2 entries"),
        (lambda r: r[2].update(image_id="a"), "record 2.*duplicate image_id 'a'"),
        (lambda r: r[0]["unobstructed"].__setitem__(1, False), "asymmetric"),
        (lambda r: r[1].pop("included"), "record 1.*missing field 'included'"),
        (lambda r: r[0]["pose"].__setitem__(3, "x"), "record 0.*16 numbers"),
    ],
)
def test_malformed_records_name_file_and_record(mutate: Any, match: str, tmp_path: Path) -> None:
    recs = copy.deepcopy(records())
    mutate(recs)
    path = tmp_path / "bad_connectivity.json"
    path.write_text(json.dumps(recs))
    with pytest.raises(DataFormatError, match=match) as info:
        load_connectivity(path)
    assert "bad_connectivity.json" in str(info.value)


def test_bad_json_names_line(tmp_path: Path) -> None:
    path = tmp_path / "x_connectivity.json"
    path.write_text('[\n{"image_id": "a",,}\n]')
    with pytest.raises(DataFormatError, match=r"x_connectivity.json:2"):
        load_connectivity(path)


def test_missing_paths(tmp_path: Path) -> None:
    with pytest.raises(DataNotFound):
        MatterportScans(tmp_path / "nope")
    with pytest.raises(DataNotFound):
        MatterportScans(tmp_path)  # exists but holds no connectivity files


def test_lazy_folder(toy_dir: Path) -> None:
    scans = MatterportScans(toy_dir / "toyhouse.json")
    assert list(scans) == ["toyhouse"]
    assert not scans._cache
    assert scans["toyhouse"].num_nodes == 9
    assert scans["toyhouse"] is scans["toyhouse"]
    with pytest.raises(NodeNotFound):
        scans["other"]


def test_real_scans_counts(scans: MatterportScans) -> None:
    assert len(scans) == 90
    graphs = [scans[s] for s in scans]
    assert sum(int(g.meta["records"]) for g in graphs) == 10_800  # type: ignore[call-overload]
    assert sum(g.num_nodes for g in graphs) == 10_567
    assert sum(g.num_edges for g in graphs) == 21_468
    lengths = np.concatenate([g.edge_array()[1] for g in graphs])
    assert np.median(lengths) == pytest.approx(2.06, abs=0.01)
    assert lengths.max() == pytest.approx(16.8, abs=0.05)
