"""The HSPNav agent's per-step state: the local map in the robot's frame, the GSP, the stop check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kgnav.envs.completion import CompletionCategories
from kgnav.envs.objectnav import GOALS
from kgnav.envs.objectnav_tasks import ObjectNavTasks
from kgnav.graph.semantic_map import Camera
from kgnav.systems.hspnav.perception import STOP_PIXELS, BlockedDirections, HSPNavPerception, masked_q


@pytest.fixture(scope="module")
def setup() -> tuple[CompletionCategories, tuple[str, ...]]:
    tasks = ObjectNavTasks(seed=0)
    return CompletionCategories.from_houses(tasks, range(3)), ("floor", "wall", *tasks.classes)


def _obs(vocab: tuple[str, ...], label: str, depth: float, pixels: int | None = None) -> dict[str, object]:
    cam = Camera()
    d = np.full((cam.height, cam.width, 1), depth, np.float32)
    top = np.full((cam.height, cam.width, 3), -1, np.int16)
    conf = np.zeros((cam.height, cam.width, 3), np.float32)
    top[..., 0], conf[..., 0] = vocab.index("floor"), 1.0
    mark = np.zeros((cam.height, cam.width), bool)
    mark.ravel()[: pixels if pixels is not None else mark.size] = True
    top[..., 0][mark] = vocab.index(label)
    return {
        "depth": d,
        "semantic_top3": top,
        "semantic_conf": conf,
        "pose": np.array([0.0, 0.0, math.pi / 2]),
        "goal": GOALS.index("bed"),
    }


def test_the_stop_check_needs_the_goal_in_view_and_on_the_map_within_reach(setup) -> None:  # type: ignore[no-untyped-def]
    cats, vocab = setup

    def fresh() -> HSPNavPerception:
        p = HSPNavPerception(cats, vocab, map_size=32)
        p.reset((0.0, 0.0, math.pi / 2), GOALS.index("bed"))
        return p

    assert fresh().observe(_obs(vocab, "bed", 0.8)).goal_seen
    assert not fresh().observe(_obs(vocab, "bed", 3.0)).goal_seen  # too far
    assert not fresh().observe(_obs(vocab, "bed", 0.8, pixels=STOP_PIXELS - 1)).goal_seen  # stray pixels
    assert not fresh().observe(_obs(vocab, "sofa", 0.8)).goal_seen  # another category
    p = fresh()
    assert p.observe(_obs(vocab, "bed", 0.8)).goal_seen
    assert not p.observe(_obs(vocab, "bed", 0.8, pixels=0)).goal_seen  # on the map beside it, but out of view
    assert p.observe(_obs(vocab, "bed", 3.0)).goal_seen  # in view again (far pixels), the near cells remembered


def test_a_wall_ahead_lands_ahead_in_the_local_map_and_makes_a_node(setup) -> None:  # type: ignore[no-untyped-def]
    cats, vocab = setup
    p = HSPNavPerception(cats, vocab, map_size=32)
    p.reset((0.0, 0.0, math.pi / 2), GOALS.index("bed"))
    state = p.observe(_obs(vocab, "bed", 2.0))  # a frame of bed 2 m along the rays, facing +y
    k = len(cats.names)
    bed = cats.names.index("bed")
    rows, _ = np.nonzero(state.local == bed)
    assert rows.size and (rows < 16).all()  # ahead of the robot (row 0 is ahead)
    assert (state.local[16:] == k).mean() > 0.9  # behind: unknown
    assert state.nodes >= 1 and state.x.shape[1] == 300 + k + 2 + 40
    ahead = state.x[0, 300 + k]  # the node's centre, ahead of the robot in its own frame
    assert ahead > 0.5


def test_a_perception_without_the_gsp_builds_an_empty_graph(setup) -> None:  # type: ignore[no-untyped-def]
    cats, vocab = setup
    with_gsp, without = (HSPNavPerception(cats, vocab, map_size=32, gsp=g) for g in (True, False))
    for p in (with_gsp, without):
        p.reset((0.0, 0.0, math.pi / 2), GOALS.index("bed"))
    a, b = with_gsp.observe(_obs(vocab, "bed", 2.0)), without.observe(_obs(vocab, "bed", 2.0))
    assert a.nodes >= 1 and b.nodes == 0 and b.x.shape[1] == a.x.shape[1] and b.edge_attr.shape[1] == 302
    assert (a.local == b.local).all() and a.goal_seen == b.goal_seen


def test_a_map_whose_labels_did_not_change_reuses_its_graph_turned_to_the_new_pose(setup, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import kgnav.systems.hspnav.perception as perception

    cats, vocab = setup
    builds = []
    build = perception.build_scene_graph
    monkeypatch.setattr(perception, "build_scene_graph", lambda *a, **k: builds.append(1) or build(*a, **k))
    p = HSPNavPerception(cats, vocab, map_size=32)
    p.reset((0.0, 0.0, math.pi / 2), GOALS.index("bed"))
    first = p.observe(_obs(vocab, "bed", 2.0))
    again = p.observe(_obs(vocab, "bed", 2.0))  # the same frame again: more confident, the same labels
    assert len(builds) == 1 and again.nodes == first.nodes >= 1 and np.array_equal(again.x, first.x)
    assert p.map is not None
    turned = p._graph(p.map, (0.5, -0.2, math.pi / 2 + 0.4))  # the kept graph in the frame of another pose
    assert len(builds) == 1
    top = np.where(p.map.observed, p.map.labels[..., 0], -1).astype(np.int16)
    for (x, edges, attr), pose in (
        (turned, (0.5, -0.2, math.pi / 2 + 0.4)),
        ((first.x, first.edge_index, first.edge_attr), (0.0, 0.0, math.pi / 2)),
    ):
        fresh = perception.gsp_arrays(
            top, cats.names, p.relations, p.aliases, p.embed, 0.05, p.map.origin, pose, p.d_max
        )
        assert all(np.array_equal(a, b) for a, b in zip((x, edges, attr), fresh, strict=True))  # as built afresh
    assert not np.array_equal(turned[0], first.x)  # the node's centre moved with the robot
    assert np.array_equal(p._graph(p.map, (0.0, 0.0, math.pi / 2))[0], first.x)  # the kept graph is unchanged
    built = len(builds)
    p.observe(_obs(vocab, "sofa", 2.0))  # other labels: a new graph
    assert len(builds) == built + 1


def test_a_direction_that_got_nowhere_is_skipped_until_the_robot_moves() -> None:
    import torch

    m = 16
    q = torch.zeros(m * m)
    ahead, left = 2 * m + m // 2, (m // 2) * m + 1  # a pixel straight ahead (top row), one to the left
    q[ahead], q[ahead + 1], q[left] = 3.0, 2.5, 2.0  # ahead + 1 is 4 degrees right of ahead
    q = masked_q(q[None], m)[0]
    blocked = BlockedDirections(m)
    pose = (1.0, 2.0, 0.3)
    assert blocked.choose(q, pose) == ahead
    assert blocked.choose(q, pose) == left  # it got nowhere: ahead and its neighbour are skipped
    turned = (1.0, 2.0, 0.3 + math.pi / 2)  # the env turned the robot to face its sub-goal, left, in vain
    assert blocked.choose(q, turned) == left  # "ahead" now points where "left" did; "left" points back: free
    assert len(blocked.blocked) == 2
    assert blocked.choose(q, turned) not in (ahead, ahead + 1, left)  # that got nowhere too: a third direction
    moved = (1.3, 2.0, 0.3)
    assert blocked.choose(q, moved) == ahead and blocked.blocked == []  # a real move clears them
    blocked.reset()
    assert blocked.choose(q, pose) == ahead
    everything = BlockedDirections(m)
    everything.blocked = [k * math.pi / 8 for k in range(16)]
    everything._last = None
    assert everything.choose(q, pose) == ahead  # every direction blocked: the plain argmax, never no choice


def test_the_segmenters_top_3_reach_the_map_with_their_confidences(setup) -> None:  # type: ignore[no-untyped-def]
    categories, vocab = setup
    obs = _obs(vocab, "bed", 1.0)
    top, conf = obs["semantic_top3"], obs["semantic_conf"]
    assert isinstance(top, np.ndarray) and isinstance(conf, np.ndarray)
    conf[..., 0] = 0.5  # bed 0.5, then chair 0.3, then bed again 0.1 (one category: 0.6 together)
    top[..., 1], conf[..., 1] = vocab.index("chair"), 0.3
    top[..., 2], conf[..., 2] = vocab.index("bed"), 0.1
    held = {}
    for k in (1, 3):
        p = HSPNavPerception(categories, vocab, 32, top_k=k, gsp=False)
        p.reset((0.0, 0.0, math.pi / 2), GOALS.index("bed"))
        p.observe(obs)
        assert p.map is not None
        seen = p.map.observed
        held[k] = (p.map.labels[seen], p.map.conf[seen])
    bed, table = categories.names.index("bed"), int(p.lookup[vocab.index("chair")])
    assert (held[1][0][:, 1] == -1).all()  # the top label only
    labels, confs = held[3]
    assert (labels[:, 0] == bed).all() and (labels[:, 1] == table).all() and (labels[:, 2] == -1).all()
    assert confs[:, 0].mean() > confs[:, 1].mean() > 0  # bed's 0.6 above chair's 0.3, fused
    with pytest.raises(Exception, match="top_k"):
        HSPNavPerception(categories, vocab, 32, top_k=4)
