"""Deterministic hashed word and character n-gram embeddings: the encoder that needs nothing."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np

from kgnav.errors import ConfigError
from kgnav.text.base import F32, TextEncoder, tokenize


class HashingEncoder(TextEncoder):
    """Each token is the signed sum of hashed random directions for the word and its character n-grams.

    Words that share n-grams ("bed", "bedroom") get correlated vectors, the same text always maps to
    the same vector on every machine (blake2b, not Python's salted ``hash``), and nothing is trained
    or downloaded. A sentence is the mean of its token vectors, L2-normalised.

    Args:
        dim: Embedding size.
        ngram: Character n-gram length (on the word padded with ``<`` and ``>``).
        seed: Changes every direction.

    Examples:
        >>> enc = HashingEncoder(dim=128)
        >>> a, b, c = enc.encode(["bedroom", "bed room", "kitchen"])
        >>> bool(a @ b > a @ c)
        True
    """

    def __init__(self, dim: int = 256, ngram: int = 3, seed: int = 0) -> None:
        super().__init__()
        if dim < 1 or ngram < 1:
            raise ConfigError("dim" if dim < 1 else "ngram", dim if dim < 1 else ngram, fix="use a positive size")
        self.dim, self.ngram, self.seed = dim, ngram, seed
        self._tokens: dict[str, F32] = {}

    def _feature(self, feature: str) -> F32:
        digest = hashlib.blake2b(f"{self.seed}|{feature}".encode(), digest_size=8).digest()
        rng = np.random.default_rng(int.from_bytes(digest, "little"))
        return rng.standard_normal(self.dim).astype(np.float32)

    def token(self, word: str) -> F32:
        """The unit vector of one token (cached)."""
        vector = self._tokens.get(word)
        if vector is None:
            padded = f"<{word}>"
            grams = [padded[i : i + self.ngram] for i in range(max(1, len(padded) - self.ngram + 1))]
            vector = self._feature("w:" + word) * 2.0 + sum((self._feature("g:" + g) for g in grams), np.float32(0))
            vector = (vector / max(float(np.linalg.norm(vector)), 1e-12)).astype(np.float32)
            self._tokens[word] = vector
        return vector

    def encode(self, texts: Sequence[str]) -> F32:
        """Sentence embeddings: mean of token vectors, L2-normalised (zeros for text without words)."""
        out = np.zeros((len(texts), self.dim), dtype=np.float32)
        for i, text in enumerate(texts):
            words = tokenize(text)
            if words:
                mean = np.mean([self.token(w) for w in words], axis=0)
                out[i] = mean / max(float(np.linalg.norm(mean)), 1e-12)
        return out

    def encode_tokens(self, text: str) -> tuple[list[str], F32]:
        """Word tokens and their vectors."""
        words = tokenize(text)
        vectors = np.stack([self.token(w) for w in words]) if words else np.zeros((0, self.dim), np.float32)
        return words, vectors
