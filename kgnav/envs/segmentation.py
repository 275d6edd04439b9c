"""A seeded stand-in for HSPNav's semantic segmenter (ACNet): ground-truth labels in, top-3 (label, confidence) out.

:func:`segment` turns a frame's true label ids (``-1``: nothing) into the top-3 labels and confidences per
pixel that the semantic map fuses (:meth:`kgnav.graph.semantic_map.SemanticMap.integrate`):

- confusions: each class is mistaken for another, for a whole episode, with probability ``confusion``
  (the seeded draw is per (episode seed, class), so a misrecognised object stays misrecognised);
- flips: each pixel's label becomes a random other class with probability ``flip``;
- misses: each pixel is left unlabelled with probability ``miss``.

The top-1 confidence is drawn in [0.5, 0.95]; the second label is the true class where the top-1 is
wrong (a random one otherwise) with a share of what is left, the third a random class with a share of
the rest; the three sum to at most 1. ``noise=None`` is the paper's "+GT" row: the true label at
confidence 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kgnav.errors import ConfigError

__all__ = ["SegmentationNoise", "segment"]


@dataclass(frozen=True)
class SegmentationNoise:
    """Rates of the segmentation errors (probabilities in [0, 1])."""

    confusion: float = 0.1
    flip: float = 0.05
    miss: float = 0.05

    def __post_init__(self) -> None:
        for name in ("confusion", "flip", "miss"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(name, value, fix="a probability in [0, 1]")


def segment(
    labels: NDArray[np.integer],
    classes: int,
    noise: SegmentationNoise | None,
    episode_seed: int = 0,
    frame_seed: int = 0,
) -> tuple[NDArray[np.int16], NDArray[np.float32]]:
    """Top-3 labels ``(H, W, 3)`` (``-1`` empty) and confidences ``(H, W, 3)`` of a true label frame ``(H, W)``.

    Args:
        labels: True label ids per pixel (``-1``: nothing seen).
        classes: Label ids are ``0 .. classes − 1``.
        noise: Error rates, or ``None`` for ground truth.
        episode_seed: Seeds the per-class confusions (fixed over an episode).
        frame_seed: Seeds the per-pixel draws of this frame.
    """
    shape = labels.shape
    top = np.full((*shape, 3), -1, np.int16)
    conf = np.zeros((*shape, 3), np.float32)
    seen = labels >= 0
    if noise is None:
        top[..., 0] = np.where(seen, labels, -1)
        conf[..., 0] = seen.astype(np.float32)
        return top, conf
    episode = np.random.default_rng([episode_seed, 0x5E6])
    confused = episode.random(classes) < noise.confusion
    other = (np.arange(classes) + episode.integers(1, max(2, classes), classes)) % classes
    mapping = np.where(confused, other, np.arange(classes))
    rng = np.random.default_rng([episode_seed, frame_seed, 0x5E7])
    truth = np.where(seen, labels, 0)
    first = mapping[truth]
    flip = rng.random(shape) < noise.flip
    first = np.where(flip, (truth + rng.integers(1, max(2, classes), shape)) % classes, first)
    keep = seen & (rng.random(shape) >= noise.miss)
    c1 = rng.uniform(0.5, 0.95, shape)
    second = np.where(first != truth, truth, (first + rng.integers(1, max(2, classes), shape)) % classes)
    c2 = (1.0 - c1) * rng.uniform(0.3, 0.9, shape)
    third = (second + rng.integers(1, max(2, classes), shape)) % classes
    third = np.where(third == first, (third + 1) % classes, third)
    c3 = np.minimum((1.0 - c1 - c2) * rng.uniform(0.0, 0.9, shape), c2)  # sorted: c1 >= c2 >= c3
    for slot, (lab, c) in enumerate(((first, c1), (second, c2), (third, c3))):
        top[..., slot] = np.where(keep, lab, -1)
        conf[..., slot] = np.where(keep, c, 0.0)
    if classes < 3:  # too few classes for three distinct labels
        top[..., classes:], conf[..., classes:] = -1, 0.0
    return top, conf
