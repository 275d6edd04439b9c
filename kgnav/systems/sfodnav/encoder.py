"""SF-ODNav's state encoder φ and its three training heads (SF-ODNav Sec. III-B, eqs. 4-5).

- :class:`StateEncoder`: image → φ ∈ R^512. A small CNN for CPU (the paper's ResNet34 from ImageNet
  weights is not loadable offline; its 512-d output size is kept).
- :class:`Reconstruction`: deconvolutions from φ back to the image, trained with MSE (L_R).
- :class:`SiameseHead`: fully connected layers ending in a 2-way softmax on a pair — achievable within a
  few steps or not (L_S, cross-entropy). The paper leaves the head's input open; ours is
  ``[φ1 · φ2, |φ1 − φ2|]`` (symmetric in the pair, as the question is).
- :func:`contrastive_loss`: eq. (4) with the cosine distance D = 1 − cos(φ1, φ2) and margins
  m1 = 0.15 (achievable pairs are pulled only to within m1, so they do not collapse) and m2 = 1.15.

Examples:
    >>> import torch
    >>> enc = StateEncoder(height=32, width=96)
    >>> phi = enc(torch.rand(2, 3, 32, 96))
    >>> phi.shape, Reconstruction(height=32, width=96)(phi).shape
    (torch.Size([2, 512]), torch.Size([2, 3, 32, 96]))
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from kgnav.errors import ConfigError
from kgnav.systems.sfodnav.successor import SF_DIM

__all__ = ["M1", "M2", "Reconstruction", "SFConfig", "SiameseHead", "StateEncoder", "contrastive_loss"]

M1 = 0.15
"""SF-ODNav eq. (4): the lower bound of the cosine distance of achievable pairs."""
M2 = 1.15
"""SF-ODNav eq. (4): the margin of unachievable pairs."""


@dataclass(frozen=True)
class SFConfig:
    """SF-ODNav's numbers. Paper-fixed values cite the paper; the rest are CPU defaults.

    Attributes:
        dim: φ and ψ size (512, Sec. III-B).
        gamma: Discount of the successor features (the paper searches it; 0.95 here).
        n_step: Steps of the multi-step target (3, eq. 7; 1 is the "without multi-step" ablation).
        sigma: Std of the Gaussian noise on φ (eq. 8 writes N(0, I); a parameter here). 0.02, the value every
            run and table of ``kgnav train sfodnav`` used (this default was 0.1 while the CLI's was 0.02).
        m1, m2: The margins of eq. (4).
    """

    dim: int = SF_DIM
    gamma: float = 0.95
    n_step: int = 3
    sigma: float = 0.02
    m1: float = M1
    m2: float = M2

    def __post_init__(self) -> None:
        if not 0.0 < self.gamma < 1.0:
            raise ConfigError("gamma", self.gamma, fix="a discount in (0, 1)")
        if self.n_step < 1:
            raise ConfigError("n_step", self.n_step, fix="1 or more steps (1: one-step TD, eq. 6)")
        if self.sigma < 0:
            raise ConfigError("sigma", self.sigma, fix="a noise std of 0 or more")
        if self.m1 >= self.m2:
            raise ConfigError("m1", (self.m1, self.m2), fix="m1 below m2 (the paper: 0.15 and 1.15)")
        if self.dim < 1:
            raise ConfigError("dim", self.dim, fix="a positive feature size")


class StateEncoder(nn.Module):
    """φ(s): four stride-2 convolutions and a linear map to ``dim`` (a CPU stand-in for ResNet34).

    Shapes:
        images: ``(B, 3, H, W)`` floats in [0, 1]; output: ``(B, dim)``
    """

    def __init__(self, height: int = 32, width: int = 96, dim: int = SF_DIM, channels: int = 32) -> None:
        super().__init__()
        if height < 16 or width < 16:
            raise ConfigError("image size", (height, width), fix="at least 16 x 16 pixels")
        self.height, self.width = height, width
        c = channels
        self.features = nn.Sequential(
            nn.Conv2d(3, c, 3, 2, 1),
            nn.ReLU(),
            nn.Conv2d(c, 2 * c, 3, 2, 1),
            nn.ReLU(),
            nn.Conv2d(2 * c, 2 * c, 3, 2, 1),
            nn.ReLU(),
            nn.Conv2d(2 * c, 4 * c, 3, 2, 1),
            nn.ReLU(),
        )
        self.grid = (-(-height // 16), -(-width // 16))
        self.project = nn.Linear(4 * c * self.grid[0] * self.grid[1], dim)

    def forward(self, images: Tensor) -> Tensor:
        """The embeddings."""
        out: Tensor = self.project(self.features(images).flatten(1))
        return out


def _norm(channels: int) -> nn.GroupNorm:
    """Group normalisation (8 channels a group where they divide) between the decoder's layers."""
    return nn.GroupNorm(max(1, channels // 8), channels)


class Reconstruction(nn.Module):
    """The L_R decoder: φ → image through transposed convolutions (trained with MSE).

    Each transposed convolution but the last is group-normalised: without it the gradient that L_R sends
    back fell about tenfold a layer, and the first layer got 8e-6 of the siamese head's (issue 41).
    """

    def __init__(self, height: int = 32, width: int = 96, dim: int = SF_DIM, channels: int = 32) -> None:
        super().__init__()
        self.height, self.width, c = height, width, channels
        self.grid = (-(-height // 16), -(-width // 16))
        self.expand = nn.Linear(dim, 4 * c * self.grid[0] * self.grid[1])
        self.layers = nn.Sequential(
            nn.ConvTranspose2d(4 * c, 2 * c, 4, 2, 1),
            _norm(2 * c),
            nn.ReLU(),
            nn.ConvTranspose2d(2 * c, 2 * c, 4, 2, 1),
            _norm(2 * c),
            nn.ReLU(),
            nn.ConvTranspose2d(2 * c, c, 4, 2, 1),
            _norm(c),
            nn.ReLU(),
            nn.ConvTranspose2d(c, 3, 4, 2, 1),
        )
        self.channels = 4 * c

    def forward(self, phi: Tensor) -> Tensor:
        """Images in [0, 1], ``(B, 3, H, W)``."""
        x = self.expand(phi).view(phi.shape[0], self.channels, *self.grid)
        out = torch.sigmoid(self.layers(x))
        return out[:, :, : self.height, : self.width]


class SiameseHead(nn.Module):
    """L_S: is a pair achievable within a few steps? Logits of the 2-way softmax (class 1: unachievable)."""

    def __init__(self, dim: int = SF_DIM, hidden: int = 256) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(2 * dim, hidden), nn.ReLU(), nn.Linear(hidden, 2))

    def forward(self, phi1: Tensor, phi2: Tensor) -> Tensor:
        """``(B, 2)`` logits from ``[φ1 · φ2, |φ1 − φ2|]``."""
        out: Tensor = self.net(torch.cat([phi1 * phi2, (phi1 - phi2).abs()], dim=1))
        return out


def contrastive_loss(phi1: Tensor, phi2: Tensor, y: Tensor, m1: float = M1, m2: float = M2) -> Tensor:
    """SF-ODNav eq. (4): E[(1 − y) max(0, D − m1)² + y max(0, m2 − D)²], D = 1 − cos(φ1, φ2).

    ``y`` is 0 for achievable pairs and 1 for unachievable ones.

    Examples:
        >>> a = torch.tensor([[1.0, 0.0]])
        >>> float(contrastive_loss(a, a, torch.tensor([0.0])))  # identical and achievable: D = 0 < m1
        0.0
        >>> round(float(contrastive_loss(a, a, torch.tensor([1.0]))), 4)  # identical but unachievable
        1.3225
    """
    if m1 >= m2:
        raise ConfigError("m1", (m1, m2), fix="m1 below m2 (the paper: 0.15 and 1.15)")
    d = 1.0 - F.cosine_similarity(phi1, phi2, dim=1)
    y = y.to(d.dtype)
    return ((1 - y) * F.relu(d - m1).pow(2) + y * F.relu(m2 - d).pow(2)).mean()
