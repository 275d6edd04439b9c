"""HSPNav's semantic map completion network (SMCN, Sec. III-B), after SSCNav's completion ResNet.

The input is the K + 1-channel local map (K class confidences and an "unknown" channel, 128 × 128); the
output is K class logits per cell (the completed map m̂_t). HSPNav names the network and its role ("an
encoder–decoder" that "predicts the semantic clues beyond the field of view") and follows SSCNav, whose
public completion network fixes the shape we keep:

- a 7 × 7 stride-2 stem convolution and a 3 × 3 stride-2 max-pool (128 → 32);
- 4 down residual stages of bottleneck blocks (1 × 1, 3 × 3, 1 × 1 convolutions with batch norm and
  leaky ReLU, a projected identity), the first with stride 2 (32 → 16);
- 5 up residual stages of "deconvolution bottleneck" blocks (the 3 × 3 a transposed convolution, the
  identity resized bilinearly), the last two with stride 2 (16 → 64), then a stride-2 transposed block to
  full size and a 1 × 1 convolution to the K logits.

SSCNav's stage widths are 64-512 with 4-24 blocks a stage (a GPU network); ``SMCNConfig.width`` scales
them (widths ``w, 2w, 4w, 8w`` down and back) and ``blocks`` sets blocks per stage, so that a CPU can
train one in minutes (``width=16, blocks=1`` by default; recorded in every checkpoint and table).
Training (:mod:`kgnav.systems.smcn.learner`) follows SSCNav's: cross-entropy over cells whose truth is known.

Examples:
    >>> import torch
    >>> net = SMCN(SMCNConfig(classes=6, width=8))
    >>> net(torch.zeros(2, 7, 128, 128)).shape
    torch.Size([2, 6, 128, 128])
"""

from __future__ import annotations

from dataclasses import dataclass

import torch.nn.functional as F
from torch import Tensor, nn

from kgnav.errors import ConfigError

__all__ = ["SMCN", "SMCNConfig", "one_hot_map"]

SMCN_CLASSES = 40
"""HSPNav Sec. IV-A: K = 40 categories (the segmenter's); the input has K + 1 channels."""
SMCN_MAP = 128
"""HSPNav's local map side (cells)."""


@dataclass(frozen=True)
class SMCNConfig:
    """The network's size.

    Attributes:
        classes: K (the input has K + 1 channels: the last is "unknown").
        width: Channels of the first stage (SSCNav: 64); the stages have w, 2w, 4w, 8w.
        blocks: Residual blocks per stage (SSCNav: 4-24).
    """

    classes: int = SMCN_CLASSES
    width: int = 16
    blocks: int = 1

    def __post_init__(self) -> None:
        for name in ("classes", "width", "blocks"):
            if getattr(self, name) < 1:
                raise ConfigError(name, getattr(self, name), fix="a positive integer")


class _Down(nn.Module):
    """Bottleneck residual block (SSCNav's ``Bottleneck``): 1×1, 3×3 (stride), 1×1, plus the identity."""

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(cin, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
            nn.LeakyReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(cout),
            nn.LeakyReLU(inplace=True),
            nn.Conv2d(cout, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.skip = (
            nn.Sequential(nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout))
            if cin != cout or stride != 1
            else nn.Identity()
        )

    def forward(self, x: Tensor) -> Tensor:
        return F.leaky_relu(self.body(x) + self.skip(x))


class _Up(nn.Module):
    """SSCNav's ``DeconvBottleneck``: the 3×3 is a transposed convolution; the identity is resized bilinearly."""

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(cin, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
            nn.LeakyReLU(inplace=True),
            nn.ConvTranspose2d(cout, cout, 3, stride=stride, padding=1, output_padding=stride - 1, bias=False),
            nn.BatchNorm2d(cout),
            nn.LeakyReLU(inplace=True),
            nn.Conv2d(cout, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.skip = (
            nn.Sequential(nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout)) if cin != cout else nn.Identity()
        )

    def forward(self, x: Tensor) -> Tensor:
        out = self.body(x)
        identity = F.interpolate(self.skip(x), size=out.shape[-2:], mode="bilinear", align_corners=True)
        return F.leaky_relu(out + identity)


def _stage(block: type[nn.Module], cin: int, cout: int, stride: int, n: int, first: bool) -> nn.Sequential:
    """``n`` blocks; the strided, width-changing one first (down) or last (up), as SSCNav's layers."""
    if first:
        return nn.Sequential(block(cin, cout, stride), *(block(cout, cout) for _ in range(n - 1)))
    return nn.Sequential(*(block(cin, cin) for _ in range(n - 1)), block(cin, cout, stride))


class SMCN(nn.Module):
    """The completion network; see the module docstring. Input ``(B, K + 1, M, M)``, output ``(B, K, M, M)``."""

    def __init__(self, config: SMCNConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or SMCNConfig()
        w, n = c.width, c.blocks
        self.stem = nn.Sequential(
            nn.Conv2d(c.classes + 1, w, 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(w),
            nn.LeakyReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
        )
        widths = [w, 2 * w, 4 * w, 8 * w]
        self.down = nn.Sequential(
            _stage(_Down, w, widths[0], 2, n, True),
            _stage(_Down, widths[0], widths[1], 1, n, True),
            _stage(_Down, widths[1], widths[2], 1, n, True),
            _stage(_Down, widths[2], widths[3], 1, n, True),
        )
        self.up = nn.Sequential(
            _stage(_Up, widths[3], widths[3], 1, n, False),
            _stage(_Up, widths[3], widths[2], 1, n, False),
            _stage(_Up, widths[2], widths[1], 1, n, False),
            _stage(_Up, widths[1], widths[0], 2, n, False),
            _stage(_Up, widths[0], w, 2, n, False),
            _Up(w, w, 2),
        )
        self.head = nn.Conv2d(w, c.classes, 1)

    def forward(self, x: Tensor) -> Tensor:
        """K logits per cell of a ``(B, K + 1, M, M)`` local map."""
        if x.shape[1] != self.config.classes + 1:
            raise ConfigError("input channels", x.shape[1], fix=f"K + 1 = {self.config.classes + 1} channels")
        out: Tensor = self.head(self.up(self.down(self.stem(x))))
        return out


def one_hot_map(labels: Tensor, classes: int) -> Tensor:
    """``(B, M, M)`` label ids (``classes`` = unknown) → the ``(B, K + 1, M, M)`` one-hot local map."""
    return F.one_hot(labels.long(), classes + 1).permute(0, 3, 1, 2).float()
