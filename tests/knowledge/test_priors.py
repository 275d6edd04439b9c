"""Priors are proper distributions and follow the facts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.errors import ConfigError
from kgnav.knowledge import default_knowledge, load
from kgnav.knowledge.priors import object_relations, object_room_prior, room_transitions


def test_object_room_prior_is_a_distribution() -> None:
    prior = object_room_prior(default_knowledge())
    assert len(prior.objects) >= 150 and len(prior.rooms) >= 25
    for m in (prior.p_room_given_object, prior.p_object_given_room):
        assert np.all(m > 0)
        np.testing.assert_allclose(m.sum(axis=1), 1.0)
    assert prior.rooms[int(np.argmax(prior.room_given_object("toilet")))] == "bathroom"
    assert prior.rooms[int(np.argmax(prior.room_given_object("refrigerator")))] == "kitchen"


def test_prior_without_smoothing_matches_counts() -> None:
    prior = object_room_prior(default_knowledge(), rooms=["kitchen", "bathroom"], objects=["sink", "towel"], alpha=0)
    # sink: kitchen 3, bathroom 3; towel: bathroom 3
    np.testing.assert_allclose(prior.counts, [[3, 3], [0, 3]])
    np.testing.assert_allclose(prior.p_room_given_object, [[0.5, 0.5], [0, 1]])
    with pytest.raises(ConfigError):
        object_room_prior(default_knowledge(), alpha=-1)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.lists(st.tuples(st.sampled_from("abcd"), st.sampled_from("abcd")), max_size=6), max_size=5),
    st.floats(0, 3),
)
def test_room_transitions_rows_are_distributions(scenes, alpha) -> None:  # type: ignore[no-untyped-def]
    a = room_transitions(scenes, rooms=list("abcd"), alpha=alpha)
    np.testing.assert_allclose(a.counts, a.counts.T)
    sums = a.matrix.sum(axis=1)
    observed = (a.counts.sum(axis=1) > 0) | (alpha > 0)
    np.testing.assert_allclose(sums[observed], 1.0)
    assert np.all(a.matrix >= 0)


def test_room_transitions_from_networkx() -> None:
    import networkx as nx

    house = nx.Graph([("kitchen", "hall"), ("hall", "bedroom")])
    a = room_transitions([house, house], alpha=0)
    assert a.rooms == ["bedroom", "hall", "kitchen"]
    np.testing.assert_allclose(a.matrix[1], [0.5, 0, 0.5])


def test_hspnav_relation_threshold(knowledge_data_dir: Path) -> None:
    kg = load(knowledge_data_dir / "hspnav_vg_relations" / "matterport3D_rels.json")
    objects = sorted({f.head for f in kg.facts_of(range(kg.num_edges))})
    rel = object_relations(kg, objects)
    adj = rel.adjacency()  # count > 3 (HSPNav)
    i, j = np.argwhere(adj)[0]
    assert rel.counts[i, :, j].max() > 3 or rel.counts[j, :, i].max() > 3
    assert np.array_equal(adj, adj.T)
    assert rel.to_scipy().nnz == int(adj.sum())
    assert (rel.adjacency(0) >= adj).all()
