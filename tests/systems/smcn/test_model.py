"""The completion network: SSCNav's shape at any width, input checks, and it can learn a map."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from kgnav.errors import ConfigError
from kgnav.systems.smcn.model import SMCN, SMCNConfig, one_hot_map


def test_shapes_stages_and_bad_input() -> None:
    net = SMCN(SMCNConfig(classes=5, width=4, blocks=2))
    assert net(torch.zeros(3, 6, 128, 128)).shape == (3, 5, 128, 128)
    assert len(net.down) == 4 and len(net.up) == 6  # 4 down stages; 5 up stages and the full-size block
    assert all(len(stage) == 2 for stage in net.down)
    with pytest.raises(ConfigError, match="K \\+ 1 = 6"):
        net(torch.zeros(1, 5, 128, 128))
    with pytest.raises(ConfigError, match="width"):
        SMCNConfig(width=0)


def test_one_hot_map_has_an_unknown_channel() -> None:
    labels = torch.tensor([[[0, 3], [2, 1]]])
    x = one_hot_map(labels, classes=3)
    assert x.shape == (1, 4, 2, 2) and x[0, 3, 0, 1] == 1 and x.sum() == 4


def test_it_learns_to_complete_a_half_seen_map() -> None:
    torch.manual_seed(0)
    truth = torch.zeros(4, 64, 64, dtype=torch.long)
    truth[:, :, 30:34] = 1  # a wall down the middle of every map
    seen = truth.clone()
    seen[:, :32] = 2  # the top half unknown (class id K = 2)
    net = SMCN(SMCNConfig(classes=2, width=8))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    x = one_hot_map(seen, 2)
    losses = []
    for _ in range(60):
        loss = F.cross_entropy(net(x), truth)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]
    with torch.no_grad():  # batch statistics (60 steps leave batch norm's running ones unsettled)
        pred = net(x).argmax(1)
    hidden_wall = pred[:, :32, 30:34]  # the unseen half of the wall is completed
    assert hidden_wall.float().mean() > 0.5
