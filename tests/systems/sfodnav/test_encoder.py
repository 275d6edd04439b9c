"""SF-ODNav's encoder heads and eq. (4); bad configurations are refused."""

from __future__ import annotations

import pytest
import torch

from kgnav.errors import ConfigError
from kgnav.systems.sfodnav.encoder import Reconstruction, SFConfig, SiameseHead, StateEncoder, contrastive_loss


@pytest.mark.parametrize(
    "bad", [{"gamma": 1.0}, {"gamma": 0.0}, {"n_step": 0}, {"sigma": -0.1}, {"m1": 1.2, "m2": 1.15}]
)
def test_bad_configurations(bad: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        SFConfig(**bad)  # type: ignore[arg-type]


def test_contrastive_loss_pulls_near_pairs_and_pushes_far_ones() -> None:
    torch.manual_seed(0)
    a = torch.randn(8, 16)
    b = torch.randn(8, 16, requires_grad=True)
    y = torch.tensor([0, 0, 0, 0, 1, 1, 1, 1])
    contrastive_loss(a, b, y).backward()
    step = b - 0.1 * b.grad  # type: ignore[operator]
    cos = torch.nn.functional.cosine_similarity
    before, after = cos(a, b.detach(), dim=1), cos(a, step.detach(), dim=1)
    assert (after[:4] > before[:4]).all()  # achievable pairs (D > m1) come closer
    moved = b.grad.abs().sum(1)[4:] > 0  # type: ignore[union-attr]
    assert (after[4:][moved] < before[4:][moved]).all()  # unachievable ones inside m2 move apart
    with pytest.raises(ConfigError):
        contrastive_loss(a, a, y, m1=2.0, m2=1.0)


def test_siamese_head_is_symmetric_and_reconstruction_learns() -> None:
    torch.manual_seed(0)
    head = SiameseHead(dim=16, hidden=8)
    p, q = torch.randn(4, 16), torch.randn(4, 16)
    assert torch.allclose(head(p, q), head(q, p))
    enc, dec = StateEncoder(32, 48, dim=32, channels=8), Reconstruction(32, 48, dim=32, channels=8)
    images = torch.rand(6, 3, 1, 1).expand(6, 3, 32, 48).contiguous()  # one colour each: learnable
    opt = torch.optim.Adam([*enc.parameters(), *dec.parameters()], lr=3e-3)
    losses = []
    for _ in range(60):
        loss = torch.nn.functional.mse_loss(dec(enc(images)), images)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.6 * losses[0]
    with pytest.raises(ConfigError):
        StateEncoder(8, 8)
