"""HSPNav's Alg. 1 (Bayesian semantic fusion): the literal algorithm, our renormalised reading, properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.errors import DataFormatError
from kgnav.graph.semantic_fusion import bayesian_fusion

LABELS = ["bed", "sofa", "table", "sink", "toilet", "chair"]


@st.composite
def semantic_sets(draw: st.DrawFn) -> tuple[list[str], list[float]]:
    labels = draw(st.lists(st.sampled_from(LABELS), min_size=1, max_size=3, unique=True))
    raw = draw(st.lists(st.floats(0.01, 1.0), min_size=len(labels) + 1, max_size=len(labels) + 1))
    total = sum(raw)
    conf = [x / total for x in raw[:-1]]  # the last share is "others"
    return labels, conf


def test_literal_decays_and_renormalised_rises() -> None:
    literal, fused = (["bed"], [0.7]), (["bed"], [0.7])
    seen = []
    for _ in range(5):  # six observations of the same 0.7 "bed"
        literal = bayesian_fusion(literal, (["bed"], [0.7]), renormalise=False)
        fused = bayesian_fusion(fused, (["bed"], [0.7]))
        seen.append(fused[1][0])
    assert math.isclose(literal[1][0], 0.7**6) and round(literal[1][0], 3) == 0.118  # the decay, taken literally
    assert all(b > a for a, b in zip(seen, seen[1:], strict=False)) and seen[-1] > 0.99


def test_missing_labels_take_alpha_of_what_is_left() -> None:
    # set 1 lacks "sofa": it gets 0.8 x (1 - 0.6); set 2 lacks "bed": 0.8 x (1 - 0.5)
    labels, conf = bayesian_fusion((["bed"], [0.6]), (["sofa"], [0.5]), renormalise=False)
    assert labels == ["bed", "sofa"]
    assert math.isclose(conf[0], 0.6 * 0.8 * 0.5) and math.isclose(conf[1], 0.5 * 0.8 * 0.4)


@settings(max_examples=200, deadline=None)
@given(semantic_sets(), semantic_sets())
def test_properties(p1: tuple[list[str], list[float]], p2: tuple[list[str], list[float]]) -> None:
    labels, conf = bayesian_fusion(p1, p2)
    again = bayesian_fusion(p2, p1)
    assert labels == again[0] and all(math.isclose(a, b) for a, b in zip(conf, again[1], strict=True))  # commutes
    assert all(0.0 <= c <= 1.0 for c in conf) and sum(conf) <= 1.0 + 1e-9
    assert conf == sorted(conf, reverse=True) and len(labels) <= 3
    assert set(labels) <= set(p1[0]) | set(p2[0])


@settings(max_examples=100, deadline=None)
@given(semantic_sets())
def test_repeating_one_observation_raises_its_top_label_toward_one(p: tuple[list[str], list[float]]) -> None:
    top = max(range(len(p[0])), key=lambda i: (p[1][i], [-ord(c) for c in p[0][i]]))
    rest = 1.0 - sum(p[1])
    if sum(1 for c in p[1] if c == p[1][top]) > 1 or p[1][top] <= rest / (40 - len(p[0])):
        return  # a tie at the top, or a label no likelier than an unnamed class: nothing should rise
    current = (p[0], p[1])
    values = []
    for _ in range(8):
        current = bayesian_fusion(current, p)
        values.append(dict(zip(*current, strict=True)).get(p[0][top], 0.0))
    assert all(b >= a - 1e-12 for a, b in zip(values, values[1:], strict=False))
    assert values[-1] > max(p[1])


@pytest.mark.parametrize("bad", [([0.5, 0.7], "sum"), ([1.2], "in \\[0, 1\\]"), ([math.nan], "in \\[0, 1\\]")])
def test_bad_sets(bad: tuple[list[float], str]) -> None:
    conf, message = bad
    labels = LABELS[: len(conf)]
    with pytest.raises(DataFormatError, match=message):
        bayesian_fusion((labels, conf), (["bed"], [0.5]))
    with pytest.raises(DataFormatError, match="repeat"):
        bayesian_fusion((["bed", "bed"], [0.2, 0.2]), (["bed"], [0.5]))
