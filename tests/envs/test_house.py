"""Procedural houses: deterministic, connected, drawn from the knowledge priors, with sensible geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.envs import HouseConfig, HouseGenerator, HousePriors
from kgnav.envs.asknav_tasks import AskNavTasks, hanna_vocabulary
from kgnav.envs.tasks import HouseTasks
from kgnav.errors import ConfigError


@pytest.fixture(scope="module")
def generator() -> HouseGenerator:
    return HouseGenerator()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_houses_are_connected_and_consistent(generator: HouseGenerator, seed: int) -> None:
    house = generator.generate(seed)
    g = house.graph
    assert len(g.components()) == 1
    assert house.node_rooms is not None and len(house.node_rooms) == g.num_nodes
    kinds = {r.kind for r in house.rooms}
    assert set(HouseConfig().required) <= kinds
    lo, hi = HouseConfig().rooms
    assert lo <= len(house.rooms) <= hi
    door = np.asarray(g.attrs["door"], dtype=bool)
    src, dst = g.edge_array()[0].T
    # lattice edges stay inside one room; only doorway viewpoints join rooms
    crossing = np.array([house.node_rooms[a] != house.node_rooms[b] for a, b in zip(src, dst, strict=True)])
    assert not (crossing & ~door[src] & ~door[dst]).any()
    # every object is seen from its own viewpoint, which lies in its room
    for k, obj in enumerate(house.objects):
        assert obj.node in house.seen_from[k].tolist()
        assert house.node_rooms[obj.node] == obj.room
    # in-room lattice steps are 1.5-2.5 m apart up to jitter (diagonals up to √2 more)
    inner = ~door[src] & ~door[dst]
    lengths = g.edge_array()[1][inner]
    assert lengths.min() > 0.5 and lengths.max() < 2.5 * np.sqrt(2) + 2 * 0.2 * np.sqrt(2) + 1.0


def test_same_seed_same_house(generator: HouseGenerator) -> None:
    a, b, c = generator.generate(5), generator.generate(5), generator.generate(6)
    assert a.graph.ids == b.graph.ids and np.array_equal(a.graph.pos, b.graph.pos)
    assert a.objects == b.objects and a.rooms == b.rooms
    assert not np.array_equal(
        a.graph.pos[: min(len(a.graph.ids), len(c.graph.ids))], c.graph.pos[: min(len(a.graph.ids), len(c.graph.ids))]
    )


def test_objects_follow_the_room_prior(generator: HouseGenerator) -> None:
    priors = generator.priors
    index = {o: i for i, o in enumerate(priors.objects)}
    rooms = {r: j for j, r in enumerate(priors.rooms)}
    for seed in range(20):
        for obj in generator.generate(seed).objects:
            assert priors.counts[index[obj.name], rooms[obj.room]] > 0  # only where the KB puts it
            if obj.colour is not None:
                assert obj.colour in {c for c, _ in priors.colours[obj.name]}


def test_adjacent_rooms_agree_with_the_room_prior(generator: HouseGenerator) -> None:
    """Doors join room pairs the room-to-room prior favours far more often than chance would."""
    a = generator.priors.adjacency
    idx = {r: i for i, r in enumerate(generator.priors.rooms)}
    door_scores, all_scores = [], []
    for seed in range(30):
        house = generator.generate(seed)
        kinds = [r.kind for r in house.rooms]
        door_scores += [a[idx[kinds[i]], idx[kinds[j]]] for _, _, i, j in house.doors]
        all_scores += [a[idx[x], idx[y]] for x in kinds for y in kinds if x != y]
    assert np.mean(door_scores) > 1.5 * np.mean(all_scores)


def test_graph_statistics_resemble_matterport(generator: HouseGenerator) -> None:
    houses = [generator.generate(s) for s in range(40)]
    nodes = np.mean([h.graph.num_nodes for h in houses])
    degree = np.mean([2 * h.graph.num_edges / h.graph.num_nodes for h in houses])
    length = np.mean(np.concatenate([h.graph.weights for h in houses]))
    # the 90 scans: 117 nodes, mean degree 4.06, mean edge 2.27 m (benchmarks/bench_envs.py prints both)
    assert 80 < nodes < 160 and 3.5 < degree < 4.6 and 1.7 < length < 2.6


def test_house_tasks_and_instructions() -> None:
    tasks = HouseTasks(seed=2, episodes=12, per_house=4)
    for i in range(len(tasks)):
        scene, task = tasks.get(i)
        ep = task.episode
        obj = scene.objects[scene.object_index[ep.obj_id]]
        assert obj.name in ep.instruction and obj.room in ep.instruction
        assert set(ep.goal_viewpoints) == set(scene.viewpoints_seeing(ep.obj_id))
        assert ep.path[-1] in ep.goal_viewpoints and scene.node_rooms[scene.graph.index_of[ep.start]] != obj.room  # type: ignore[index]
        assert scene.graph.path_length(ep.path) == pytest.approx(
            min(scene.graph.distance(ep.start, v) for v in ep.goal_viewpoints)
        )
    assert tasks.get(5)[1] == HouseTasks(seed=2, episodes=12, per_house=4).get(5)[1]
    with pytest.raises(ConfigError, match="episode"):
        tasks.get(12)


def test_asknav_uses_the_asknav_vocabulary(knowledge_data_dir) -> None:  # type: ignore[no-untyped-def]
    folder = knowledge_data_dir / "vnla_hanna_labels"
    vocab = hanna_vocabulary(folder)
    assert vocab is not None and len(vocab[0]) == 289
    tasks = AskNavTasks(seed=0, episodes=10, per_house=5, labels_dir=folder)
    assert set(tasks.labels) <= set(vocab[0])
    for i in range(10):
        _scene, task = tasks.get(i)
        text = task.episode.instruction
        assert text.startswith("Find ") and f" {task.target} in the " in text
        room_name = tasks.room_names.get(task.room or "", task.room)
        assert text.endswith(f"{room_name}.")


def test_asknav_without_labels_uses_the_shipped_knowledge() -> None:
    tasks = AskNavTasks(seed=0, episodes=4, per_house=2, labels_dir=None)
    assert tasks.vocabulary_source == "shipped knowledge"
    assert set(tasks.labels) == set(HousePriors().objects)


def test_bad_config() -> None:
    with pytest.raises(ConfigError, match="spacing"):
        HouseConfig(spacing=(2.5, 1.5))
    with pytest.raises(ConfigError, match="rooms"):
        HouseConfig(rooms=(2, 3))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_objects_have_boxes_that_meet_no_wall_door_or_other_object(generator: HouseGenerator, seed: int) -> None:
    from kgnav.envs.house_layout import DOOR_CLEARANCE, GAP, WALL_CLEARANCE

    house = generator.generate(seed)
    by_id = {o.obj_id: o for o in house.objects}
    floor = []
    for obj in house.objects:
        assert obj.size is not None and obj.position is not None
        w, d, h = obj.size
        x, y, z = obj.position
        box = (x - w / 2, y - d / 2, x + w / 2, y + d / 2)
        if abs(z - h / 2) < 1e-9:  # stands on the floor: inside one room, clear of its doors
            room = next(r for r in house.rooms if r.box[0] <= x <= r.box[2] and r.box[1] <= y <= r.box[3])
            assert box[0] >= room.box[0] + WALL_CLEARANCE - 1e-9 and box[2] <= room.box[2] - WALL_CLEARANCE + 1e-9
            assert box[1] >= room.box[1] + WALL_CLEARANCE - 1e-9 and box[3] <= room.box[3] - WALL_CLEARANCE + 1e-9
            for dx, dy, _, _ in house.doors:
                gap = np.hypot(max(0.0, box[0] - dx, dx - box[2]), max(0.0, box[1] - dy, dy - box[3]))
                assert gap >= DOOR_CLEARANCE - 1e-9
            floor.append(box)
        else:  # stands on (or in) the object it relates to, inside that one's footprint
            support = [by_id[t] for r, t in obj.relations if r in ("on", "in")]
            assert any(
                abs(s.position[0] - x) <= (s.size[0] - w) / 2 + 1e-9
                and abs(s.position[1] - y) <= (s.size[1] - d) / 2 + 1e-9
                for s in support  # type: ignore[index]
            )
    b = np.array(floor)
    for k in range(len(b)):  # no two floor footprints come within GAP
        o = b[k + 1 :]
        close = (b[k, 0] < o[:, 2] + GAP - 1e-9) & (o[:, 0] < b[k, 2] + GAP - 1e-9)
        close &= (b[k, 1] < o[:, 3] + GAP - 1e-9) & (o[:, 1] < b[k, 3] + GAP - 1e-9)
        assert not close.any()


def test_most_knowledge_relations_are_realised_within_a_metre(generator: HouseGenerator) -> None:
    from kgnav.envs.house_layout import relation_distances

    gaps, drawn, dropped = [], 0, 0
    for seed in range(40):
        house = generator.generate(seed)
        gaps.append(relation_distances(house)[1])
        drawn += len(house.objects) + house.dropped
        dropped += house.dropped
    d = np.vstack(gaps)
    assert len(d) > 40 * 4  # several relations per house
    assert (d[:, 0] <= 1.0).mean() >= 0.6  # footprint distance (the floor)
    assert (d[:, 1] < 1.0).mean() >= 0.6  # centre distance (the object graph's d_max rule)
    assert dropped / drawn < 0.02
