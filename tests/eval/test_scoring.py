"""The batched scorer equals the scalar definitions; real ground-truth paths score perfectly."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.datasets.vln import Episode, Prediction, load_annotations, load_objects
from kgnav.errors import PredictionError
from kgnav.eval import metrics as M
from kgnav.eval.scoring import Scorer, evaluate
from kgnav.graph import MatterportScans, NavGraph


@st.composite
def walks(draw: st.DrawFn, graph: NavGraph, start: int, max_len: int = 12) -> list[str]:
    path = [start]
    for _ in range(draw(st.integers(0, max_len))):
        nbrs = list(graph.neighbor_indices(path[-1])) + [path[-1]]  # staying put is allowed
        path.append(int(draw(st.sampled_from(nbrs))))
    return [graph.ids[i] for i in path]


def scalar_scores(g: NavGraph, ep: Episode, traj: list[str], objid: str | None, variant: str) -> dict[str, float]:
    d = g.distances
    p, r = list(g.indices_of(traj)), list(g.indices_of(ep.path))
    goal = r[-1]
    ne = M.navigation_error(d, p, goal)
    tl = M.trajectory_length(d, p)
    if ep.task == "reverie":
        goals = list(g.indices_of(ep.goal_viewpoints))
        sr, osr = M.reverie_success(p[-1], goals), M.reverie_oracle_success(p, goals)
    else:
        sr, osr = M.success(ne), M.oracle_success(d, p, goal)
    gt_len = M.trajectory_length(d, r)
    spl = M.spl_duet(sr, gt_len, tl) if variant == "duet" else M.spl(sr, float(d[r[0], goal]), tl)
    nd = M.ndtw(d, p, r)
    out = {
        "ne": ne,
        "tl": tl,
        "sr": sr,
        "osr": osr,
        "spl": spl,
        "ndtw": nd,
        "sdtw": M.sdtw(sr, nd),
        "cls": M.cls(d, p, r),
    }
    if ep.task == "reverie":
        rgs = M.rgs(objid, ep.obj_id)
        weight = (
            spl / sr
            if sr
            else (M.spl_duet(1.0, gt_len, tl) if variant == "duet" else M.spl(1.0, float(d[r[0], goal]), tl))
        )
        out.update(rgs=rgs, rgspl=rgs * weight)
    return out


def toy_episodes(scans: MatterportScans) -> list[Episode]:
    return load_annotations(Path(scans.root) / ".." / "toy_r2r.json")


@settings(max_examples=40, deadline=None)
@given(st.data(), st.sampled_from(["official", "duet"]))
def test_batched_equals_scalar_on_toy(toy_dir: Path, data: st.DataObject, variant: str) -> None:
    scans = MatterportScans(toy_dir / "toyhouse.json")
    g = scans["toyhouse"]
    episodes = load_annotations(toy_dir / "toy_r2r.json")
    trajs = [data.draw(walks(g, g.index(ep.start))) for ep in episodes]
    got = Scorer(scans, spl_variant=variant).score(episodes, trajs)  # type: ignore[arg-type]
    for b, ep in enumerate(episodes):
        for key, want in scalar_scores(g, ep, trajs[b], None, variant).items():
            assert got[key][b] == pytest.approx(want, abs=1e-12), key


def test_batched_equals_scalar_on_real_reverie(scans: MatterportScans, vln_dir: Path) -> None:
    objects = load_objects(vln_dir / "REVERIE_objects_by_viewpoint.json")
    episodes = load_annotations(vln_dir / "REVERIE_v2_val_seen.json", objects=objects)[::7]
    rng = np.random.default_rng(0)
    trajs, objids = [], []
    for ep in episodes:
        g = scans[ep.scan]
        path = [g.index(ep.start)]
        for _ in range(int(rng.integers(0, 10))):
            path.append(int(rng.choice(g.neighbor_indices(path[-1]))))
        trajs.append([g.ids[i] for i in path])
        objids.append(ep.obj_id if rng.random() < 0.5 else "-1")
    for variant in ("official", "duet"):
        got = Scorer(scans, spl_variant=variant).score(episodes, trajs, objids)  # type: ignore[arg-type]
        for b in range(0, len(episodes), 5):
            want = scalar_scores(scans[episodes[b].scan], episodes[b], trajs[b], objids[b], variant)
            for key, value in want.items():
                assert got[key][b] == pytest.approx(value, abs=1e-12), key


def test_ground_truth_r2r_train_is_perfect(scans: MatterportScans, vln_dir: Path) -> None:
    episodes = load_annotations(vln_dir / "R2R_train.json")
    result = evaluate(scans, episodes, [Prediction(e.instr_id, e.path) for e in episodes])
    for key in ("sr", "spl", "ndtw", "osr", "sdtw", "cls"):
        assert result.summary[key] == pytest.approx(1.0, abs=1e-12), key
    annotated = np.array([e.distance for e in episodes])
    assert np.max(np.abs(result.columns["tl"] - annotated)) <= 0.01 / 2 + 1e-9  # rounded to centimetres


def test_reverie_success_uses_object_visibility(scans: MatterportScans, vln_dir: Path) -> None:
    objects = load_objects(vln_dir / "REVERIE_objects_by_viewpoint.json")
    ep = load_annotations(vln_dir / "REVERIE_v2_val_unseen.json", objects=objects)[0]
    g = scans[ep.scan]
    # stop one step short of the end: success exactly when that viewpoint sees the object
    short = list(ep.path[:-1])
    got = Scorer(scans).score([ep], [short], [ep.obj_id])
    assert got["sr"][0] == float(short[-1] in ep.goal_viewpoints)
    assert got["rgs"][0] == 1.0
    assert ep.goal_viewpoints and all(v in g for v in ep.goal_viewpoints)


def test_bad_predictions_name_instr_and_step(toy_dir: Path) -> None:
    scans = MatterportScans(toy_dir / "toyhouse.json")
    episodes = load_annotations(toy_dir / "toy_r2r.json")
    scorer = Scorer(scans, source="preds.json")
    with pytest.raises(
        PredictionError, match=r"preds.json: instr_id '1_0', step 2: moves from 'kitchen_b' to 'hall_b'"
    ):
        scorer.score(episodes[:1], [["kitchen_a", "kitchen_b", "hall_b"]])
    with pytest.raises(PredictionError, match=r"step 1: trajectory viewpoint 'nowhere'"):
        scorer.score(episodes[:1], [["kitchen_a", "nowhere"]])
    with pytest.raises(PredictionError, match=r"step 0: starts at"):
        scorer.score(episodes[:1], [["hall_a"]])
    with pytest.raises(PredictionError, match="'9_9'.*not an instruction"):
        evaluate(scans, episodes, [Prediction("9_9", ("kitchen_a",))])


def test_instructions_sharing_a_path_score_as_each_alone(toy_dir: Path) -> None:
    """A path read once for the instructions that share it: the same columns, and its errors name the first."""
    scans = MatterportScans(toy_dir / "toyhouse.json")
    episodes = load_annotations(toy_dir / "toy_r2r.json")
    shared = [dataclasses.replace(e, instr_id=f"{e.instr_id}{k}") for e in episodes for k in range(3)]
    trajs = [list(e.path[: 1 + i % len(e.path)]) for i, e in enumerate(shared)]
    together = Scorer(scans).score(shared, trajs)
    for b, (ep, traj) in enumerate(zip(shared, trajs, strict=True)):
        alone = Scorer(scans).score([ep], [traj])
        for key, column in alone.items():
            assert together[key][b] == column[0], key
    bad = Episode("7_0", shared[0].scan, (*shared[0].path, "nowhere"), "x", 0.0, "r2r", ("nowhere",))
    twice = [shared[0], bad, dataclasses.replace(bad, instr_id="7_1")]
    with pytest.raises(PredictionError, match=r"instr_id '7_0'.*ground-truth path viewpoint 'nowhere'"):
        Scorer(scans).score(twice, [list(e.path[:1]) for e in twice])


def test_missing_and_strict(toy_dir: Path) -> None:
    scans = MatterportScans(toy_dir / "toyhouse.json")
    episodes = load_annotations(toy_dir / "toy_r2r.json")
    result = evaluate(scans, episodes, [Prediction("1_0", episodes[0].path)])
    assert result.summary["n"] == 1 and result.summary["missing"] == 2
    assert result.missing == ["1_1", "2_0"]
    assert list(result.to_pandas().index) == ["1_0"]
    with pytest.raises(PredictionError, match="2 instructions have no prediction"):
        evaluate(scans, episodes, [Prediction("1_0", episodes[0].path)], strict=True)
