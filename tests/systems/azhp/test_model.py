"""AZHP's modules: eq. 5 zone numbers, eq. 11 labels, SZP masks and partitions, GZS / SSM, gradients."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from kgnav.errors import ConfigError
from kgnav.graph.zones import heuristic_centres, heuristic_partition, heuristic_partitions, zone_number
from kgnav.systems.azhp.model import NODE_EXTRA, AZHPConfig, AZHPModel
from kgnav.systems.azhp.szp import SceneZonePartition

EQ5 = [(1, 0.3, 1), (3, 0.3, 1), (4, 0.3, 2), (10, 0.3, 3), (11, 0.3, 4), (5, 0.8, 4), (9, 0.0, 1), (7, 0.6, 5)]


@pytest.mark.parametrize(("visit_len", "ratio", "expected"), EQ5)
def test_zone_number_eq5(visit_len: int, ratio: float, expected: int) -> None:
    assert zone_number(visit_len, ratio) == expected == max(1, math.ceil(visit_len * ratio - 1e-9))


def test_zone_number_rejects_bad_ratio() -> None:
    with pytest.raises(ConfigError, match="ratio"):
        zone_number(5, 1.5)


def test_eq11_on_a_hand_made_graph() -> None:
    # seven nodes on a line, 2 m apart, visited in order 0..6; N_z = 3 -> step = 2, centres round(2), round(4), round(6)
    assert heuristic_centres(7, 3) == [1, 3, 5]
    x = np.arange(7) * 2.0
    dist = np.abs(x[:, None] - x[None, :])
    centres, labels = heuristic_partition(dist, list(range(7)), 3)
    assert centres.tolist() == [1, 3, 5]
    assert labels.tolist() == [0, 0, 0, 1, 1, 2, 2]  # ties go to the earlier centre (argmin)
    # visited in another order: centres follow the visit order, not the index
    centres, _ = heuristic_partition(dist, [6, 5, 4, 3, 2, 1, 0], 3)
    assert centres.tolist() == [5, 3, 1]


def test_batched_heuristic_partitions_equal_each_graph_alone() -> None:
    """Padded graphs of different sizes, orders with repeats, more zones than visits, distance ties."""
    rng = np.random.default_rng(0)
    sizes, n = [7, 1, 12, 4, 9], 12
    dist = np.zeros((len(sizes), n, n))
    orders, zones = [], [3, 1, 5, 9, 2]
    for j, k in enumerate(sizes):
        xy = rng.integers(0, 4, (k, 2)).astype(float)  # integer points: ties between centres
        dist[j, :k, :k] = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
        dist[j, k:, :] = dist[j, :, k:] = rng.random()  # padding holds other values
        visited = rng.permutation(k)[: max(1, k - 2)].tolist()
        orders.append(visited + visited[:2])  # revisits come again at the end
    centres, labels = heuristic_partitions(dist, orders, zones, sizes)
    assert centres.shape == (
        5,
        max(len(heuristic_partition(dist[j, :k, :k], orders[j], zones[j])[0]) for j, k in enumerate(sizes)),
    )
    for j, k in enumerate(sizes):
        c, lab = heuristic_partition(dist[j, :k, :k], orders[j], zones[j])
        assert centres[j, : len(c)].tolist() == c.tolist() and (centres[j, len(c) :] == -1).all()
        assert labels[j, :k].tolist() == lab.tolist() and not labels[j, k:].any()


def _graph(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    xy = torch.rand(1, n, 2, generator=g) * 15
    return torch.randn(1, n, 16, generator=g), torch.cdist(xy, xy)


def test_szp_masks_beyond_thr_d() -> None:
    szp = SceneZonePartition(16, thr_d=6.0)
    h, dist = _graph(12, 0)
    mask = torch.ones(1, 12, dtype=torch.bool)
    out = szp(h, dist, mask, torch.tensor([3]))
    far = (dist >= 6.0) & ~torch.eye(12, dtype=torch.bool)[None]
    assert torch.isinf(out.scores[far]).all() and (out.scores[far] < 0).all()
    assert torch.isfinite(out.scores[~far]).all()
    assert out.scores.shape == (1, 12, 12) and out.zones.shape == (1, 12, 16) and out.probs.shape == (1, 12, 3)
    assert torch.allclose(out.probs.sum(-1), torch.ones(1, 12))
    # padding: a padded node is never a centre, never a neighbour
    pad = torch.tensor([[True] * 10 + [False] * 2])
    out = szp(h, dist, pad, torch.tensor([3]))
    assert not bool(torch.isin(out.centres, torch.tensor([10, 11])).any())
    assert torch.isinf(out.phi[0, 10:]).all()


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 30), k=st.integers(1, 8), thr=st.sampled_from([0.0, 3.0, 6.0, 8.0]), seed=st.integers(0, 999))
def test_every_node_in_exactly_one_zone(n: int, k: int, thr: float, seed: int) -> None:
    torch.manual_seed(seed)
    szp = SceneZonePartition(16, thr_d=thr)
    h, dist = _graph(n, seed)
    out = szp(h, dist, torch.ones(1, n, dtype=torch.bool), torch.tensor([k]))
    centres = out.centres[0][out.centres[0] >= 0]
    assert len(centres) == min(k, n) and len(set(centres.tolist())) == len(centres)
    assign = out.assign[0]
    assert assign.shape == (n,) and bool(((assign >= 0) & (assign < len(centres))).all())
    assert bool((assign[centres] == torch.arange(len(centres))).all())  # a centre lies in its own zone
    assert torch.allclose(out.probs[0, :, : len(centres)].sum(-1), torch.ones(n))


def test_gradients_reach_every_parameter() -> None:
    torch.manual_seed(0)
    cfg = AZHPConfig(dim=32, width=16, heads=4, text_dim=24)
    model = AZHPModel(cfg)
    nodes, tokens = torch.randn(2, 7, 24 + NODE_EXTRA), torch.randn(2, 5, 24)
    node_mask, token_mask = torch.ones(2, 7, dtype=torch.bool), torch.ones(2, 5, dtype=torch.bool)
    t, sentence = model.encode_instruction(tokens, token_mask)
    h = model.encode_nodes(nodes, node_mask, t, token_mask)
    xy = torch.rand(2, 7, 2) * 8
    part = model.szp(h, torch.cdist(xy, xy), node_mask, torch.tensor([3, 2]))
    zones = torch.gather(part.zones, 1, part.centres.clamp(min=0)[..., None].expand(-1, -1, 32))
    gzs = model.gzs(sentence, zones, part.centres >= 0)
    logits = model.navigator.logits(h, sentence, torch.tensor([0, 1]), node_mask)
    ssm = model.ssm(sentence, h[:, 0])
    objects = model.object_scores(torch.randn(2, 4, 24), sentence, torch.ones(2, 4, dtype=torch.bool))
    values = model.value(model.value_low, h, node_mask, sentence) + model.value(
        model.value_high, h, node_mask, sentence
    )
    loss = torch.log_softmax(logits, 1)[:, 0].sum() + torch.log_softmax(gzs, 1)[:, 0].sum() + ssm.sum()
    loss = loss + torch.log(part.probs.clamp(min=1e-8))[..., 0].sum() + part.phi.sum() + objects.sum() + values.sum()
    loss.backward()
    missing = [name for name, p in model.named_parameters() if p.grad is None or not bool(p.grad.abs().sum() > 0)]
    assert missing == []


def test_the_critics_train_their_heads_and_nothing_below_them() -> None:
    torch.manual_seed(0)
    model = AZHPModel(AZHPConfig(dim=32, width=16, heads=4, text_dim=24))
    nodes, tokens = torch.randn(2, 7, 24 + NODE_EXTRA), torch.randn(2, 5, 24)
    node_mask, token_mask = torch.ones(2, 7, dtype=torch.bool), torch.ones(2, 5, dtype=torch.bool)
    t, sentence = model.encode_instruction(tokens, token_mask)
    h = model.encode_nodes(nodes, node_mask, t, token_mask)
    for head in (model.value_low, model.value_high):
        model.zero_grad(set_to_none=True)
        model.value(head, h, node_mask, sentence).pow(2).sum().backward(retain_graph=True)
        trained = {name.split(".")[0] for name, p in model.named_parameters() if p.grad is not None}
        assert trained == {"value_low" if head is model.value_low else "value_high"}


def test_gzs_and_ssm_follow_their_equations() -> None:
    torch.manual_seed(1)
    model = AZHPModel(AZHPConfig(dim=16, width=8, heads=2, text_dim=8))
    sentence, zones = torch.randn(1, 16), torch.randn(1, 3, 16)
    scale = 8**0.5  # 1/sqrt(D_w), as the authors' code
    expected = torch.tanh(model.gzs.w_i(sentence)) @ torch.tanh(model.gzs.w_z(zones[0])).T / scale  # eq. 8
    assert torch.allclose(model.gzs(sentence, zones, torch.ones(1, 3, dtype=torch.bool)), expected)
    current = torch.randn(1, 16)
    eq10 = torch.sigmoid((torch.tanh(model.ssm.w_i(sentence)) * torch.tanh(model.ssm.w_s(current))).sum(-1) / scale)
    assert torch.allclose(model.ssm(sentence, current), eq10)


def test_config_checks() -> None:
    assert AZHPConfig().ratio == 0.3 and AZHPConfig().thr_d == 6.0 and AZHPConfig().width == 128
    assert (AZHPConfig().lambda_zp, AZHPConfig().lambda_zs, AZHPConfig().lambda_nav) == (0.1, 2.5, 2.0)
    with pytest.raises(ConfigError, match="variant"):
        AZHPConfig(variant="deluxe")
    with pytest.raises(ConfigError, match="thr_s"):
        AZHPConfig(thr_s=2.0)


def test_packed_layers_equal_the_padded_decoder_layers() -> None:
    """The navigator runs its projections on real nodes only; the result equals the padded layers'."""
    from kgnav.systems.azhp.navigator import ZoneNavigator

    torch.manual_seed(0)
    nav = ZoneNavigator(32, 2, 4).eval()
    x = torch.randn(5, 9, 32)
    mask = torch.arange(9)[None] < torch.tensor([9, 3, 5, 1, 7])[:, None]
    tokens = torch.randn(5, 6, 32)
    token_mask = torch.arange(6)[None] < torch.tensor([6, 2, 4, 1, 5])[:, None]
    ref = x
    for layer in nav.layers:
        ref = layer(ref, tokens, tgt_key_padding_mask=~mask, memory_key_padding_mask=~token_mask)
    got = nav.encode(x, mask, tokens, token_mask)
    assert torch.allclose(ref[mask], got[mask], atol=1e-5) and (got[~mask] == 0).all()


def test_graphs_sharing_an_attention_row_stay_apart() -> None:
    """Graphs packed several to a row (block-diagonal masks) give what each gives alone, values and gradients."""
    from kgnav.systems.azhp.navigator import ZoneNavigator, pack_rows

    torch.manual_seed(1)
    nav = ZoneNavigator(32, 2, 4)
    sizes, lengths = torch.tensor([9, 3, 5, 1, 7, 2, 2, 4]), torch.tensor([6, 2, 4, 1, 5, 3, 6, 2])
    mask, token_mask = torch.arange(9)[None] < sizes[:, None], torch.arange(6)[None] < lengths[:, None]
    rows = pack_rows(mask, token_mask)
    assert rows.rows < len(sizes) and rows.rows * rows.width >= int(sizes.sum())  # graphs share rows
    x, tokens = torch.randn(8, 9, 32, requires_grad=True), torch.randn(8, 6, 32, requires_grad=True)
    weights = torch.randn(8, 9, 32)
    (nav.encode(x, mask, tokens, token_mask) * weights).sum().backward()
    packed = x.grad.clone(), tokens.grad.clone()
    x.grad, tokens.grad = None, None
    together = nav.encode(x, mask, tokens, token_mask).detach()
    for e in range(8):  # a batch of one is never packed
        alone = nav.encode(x[e : e + 1], mask[e : e + 1], tokens[e : e + 1], token_mask[e : e + 1])
        assert torch.allclose(alone[0][mask[e]], together[e][mask[e]], atol=1e-5)
        (alone * weights[e : e + 1]).sum().backward()
    assert torch.allclose(packed[0], x.grad, atol=1e-5) and torch.allclose(packed[1], tokens.grad, atol=1e-5)


def test_a_graph_without_nodes_leaves_the_rows_of_the_others_alone() -> None:
    from kgnav.systems.azhp.navigator import ZoneNavigator

    torch.manual_seed(2)
    nav = ZoneNavigator(16, 1, 2).eval()
    mask = torch.arange(4)[None] < torch.tensor([3, 0, 2])[:, None]
    token_mask = torch.ones(3, 5, dtype=torch.bool)
    x, tokens = torch.randn(3, 4, 16), torch.randn(3, 5, 16)
    got = nav.encode(x, mask, tokens, token_mask)
    for e in (0, 2):
        alone = nav.encode(x[e : e + 1], mask[e : e + 1], tokens[e : e + 1], token_mask[e : e + 1])
        assert torch.allclose(alone[0][mask[e]], got[e][mask[e]], atol=1e-5)
    assert (got[1] == 0).all()
