"""HSPNav's network: a Q per pixel, the graph branch reached only through cross-attention, -GSP without it."""

from __future__ import annotations

import pytest
import torch

from kgnav.errors import ConfigError
from kgnav.systems.hspnav.model import HSPNavConfig, HSPNavNet

CFG = HSPNavConfig(classes=5, map_size=16, dim=16, node_dim=7, edge_dim=3, goal_categories=(0, 1, 2, 3, 4, 0, 1))


def _graphs() -> tuple[torch.Tensor, ...]:
    torch.manual_seed(0)
    x = torch.randn(5, 7)  # sample 0: nodes 0-2, sample 1: nodes 3-4
    edge_index = torch.tensor([[0, 1, 1, 2, 3, 4], [1, 0, 2, 1, 4, 3]])
    edge_attr = torch.randn(6, 3)
    batch = torch.tensor([0, 0, 0, 1, 1])
    return x, edge_index, edge_attr, batch


def test_q_per_pixel_and_the_graph_matters_only_with_gsp() -> None:
    torch.manual_seed(0)
    net = HSPNavNet(CFG).eval()
    local, goal = torch.rand(2, 6, 16, 16), torch.tensor([1, 4])
    x, ei, ea, batch = _graphs()
    q = net(local, goal, x, ei, ea, batch)
    assert q.shape == (2, 256)
    other = x.clone()
    other[3:] += 1.0  # only sample 1's graph changes
    q2 = net(local, goal, other, ei, ea, batch)
    assert torch.allclose(q[0], q2[0], atol=1e-6) and not torch.allclose(q[1], q2[1])
    empty = net(local, goal)  # nothing seen yet: attends to the "no object" key
    assert empty.shape == (2, 256) and torch.isfinite(empty).all()
    flat = HSPNavNet(HSPNavConfig(**{**CFG.__dict__, "gsp": False})).eval()
    assert not any("blocks" in n or "cross" in n for n, _ in flat.named_parameters())
    assert torch.equal(flat(local, goal, x, ei, ea, batch), flat(local, goal, other, ei, ea, batch))


def test_node_order_does_not_matter() -> None:
    net = HSPNavNet(CFG).eval()
    local, goal = torch.rand(2, 6, 16, 16), torch.tensor([0, 2])
    x, ei, ea, batch = _graphs()
    perm = torch.tensor([2, 0, 1, 4, 3])  # new position -> old node
    inverse = torch.empty_like(perm)
    inverse[perm] = torch.arange(5)
    q = net(local, goal, x, ei, ea, batch)
    qp = net(local, goal, x[perm], inverse[ei], ea, batch[perm])
    assert torch.allclose(q, qp, atol=1e-5)


def test_bad_sizes() -> None:
    with pytest.raises(ConfigError, match="multiple of 8"):
        HSPNavConfig(map_size=20)
    with pytest.raises(ConfigError, match="heads"):
        HSPNavConfig(dim=18)


def test_the_map_self_attention_lets_a_far_pixel_see_the_robots_surroundings() -> None:
    torch.manual_seed(0)
    for blocks, sees in ((0, False), (1, True)):
        net = HSPNavNet(HSPNavConfig(classes=5, map_size=32, dim=16, gsp=False, map_blocks=blocks, goal_input="tiled"))
        local = torch.zeros(1, 6, 32, 32, requires_grad=True)
        q = net(local, torch.tensor([2]))
        q[0, 0].backward()  # the top-left corner pixel, 2.2 m from the robot at 0.1 m
        centre = local.grad[0, :, 12:20, 12:20].abs().sum().item()  # type: ignore[union-attr]
        assert (centre > 0) == sees


def test_the_goal_enters_the_first_layer_as_the_authors_tiled_one_hot_and_as_its_cells() -> None:
    local = torch.zeros(2, 6, 16, 16)
    local[:, 5] = 1.0  # all unknown ...
    local[0, 5, 2, 3], local[0, 3, 2, 3] = 0.0, 1.0  # ... but one cell of category 3 in sample 0
    goal = torch.tensor([3, 6])  # goal 3 is category 3; goal 6 is category 1
    for mode, extra in (("token", 0), ("tiled", 7), ("mask", 8)):
        net = HSPNavNet(HSPNavConfig(**{**CFG.__dict__, "goal_input": mode}))
        x = net._with_goal(local, goal)
        assert x.shape == (2, 6 + extra, 16, 16) and torch.equal(x[:, :6], local)
        if extra:
            assert torch.equal(x[:, 6:13, 0, 0], torch.eye(7)[goal]) and torch.equal(
                x[:, 6:13].amax((2, 3)), x[:, 6:13, 0, 0]
            )
        if mode == "mask":
            assert x[0, 13].sum() == 1 and x[0, 13, 2, 3] == 1 and x[1, 13].sum() == 0
    with pytest.raises(ConfigError, match="goal_categories"):
        HSPNavNet(HSPNavConfig(classes=5, map_size=16, dim=16))
    with pytest.raises(ConfigError, match="goal_input"):
        HSPNavConfig(goal_input="late")
