"""The text-encoder interface and the label cache every encoder shares."""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]
_WORD = re.compile(r"[a-z0-9]+(?:'[a-z]+)?")


def tokenize(text: str) -> list[str]:
    """Lower-cased word tokens ("Go to the dining-room." -> ["go", "to", "the", "dining", "room"])."""
    return _WORD.findall(text.lower())


class TextEncoder(ABC):
    """Maps text to vectors. Subclasses implement :meth:`encode` and :meth:`encode_tokens`.

    Attributes:
        dim: Embedding size.
    """

    dim: int

    def __init__(self) -> None:
        self._labels: dict[str, F32] = {}

    @abstractmethod
    def encode(self, texts: Sequence[str]) -> F32:
        """Sentence embeddings, L2-normalised.

        Shapes:
            output: ``(len(texts), dim)``
        """

    @abstractmethod
    def encode_tokens(self, text: str) -> tuple[list[str], F32]:
        """Tokens of ``text`` and one embedding per token.

        Shapes:
            output[1]: ``(len(tokens), dim)``
        """

    def encode_labels(self, labels: Sequence[str]) -> F32:
        """Embeddings of short labels ("dining table"), computed once per label and cached.

        Shapes:
            output: ``(len(labels), dim)``
        """
        missing = list(dict.fromkeys(lab for lab in labels if lab not in self._labels))
        if missing:
            for label, vector in zip(missing, self.encode(missing), strict=True):
                self._labels[label] = vector
        if not labels:
            return np.zeros((0, self.dim), dtype=np.float32)
        return np.stack([self._labels[lab] for lab in labels])

    @property
    def cached_labels(self) -> int:
        """How many label embeddings the cache holds."""
        return len(self._labels)
