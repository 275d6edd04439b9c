"""How the AZHP agent encodes instructions: once per text, kept per slot, or together with gradients.

Without gradients each slot keeps its instruction's tokens with every navigator layer's keys and values;
with gradients the instructions of the episodes that decide together are encoded in one graph that their
later decisions share (:class:`EncodedGroup`), until the weights change or a slot starts an episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn
from torch.nn.utils.rnn import pad_sequence

from kgnav.systems.azhp.model import AZHPConfig, AZHPModel
from kgnav.systems.azhp.state import EpisodeMemory
from kgnav.text import HashingEncoder

__all__ = ["EncodedGroup", "InstructionEncoding"]


@dataclass
class EncodedGroup:
    """The instructions of episodes that decide together, encoded in one call with gradients.

    ``episodes``: each slot's :class:`EpisodeMemory` when encoded (a slot that starts another episode leaves
    the group); ``rows``: each slot's row of the tensors; ``memory``: each navigator layer's keys and values.
    """

    version: tuple[tuple[int, int], ...]
    episodes: dict[int, EpisodeMemory]
    rows: dict[int, int]
    tokens: Tensor
    sentence: Tensor
    mask: Tensor
    memory: list[tuple[Tensor, Tensor]]


class InstructionEncoding:
    """The instruction-encoding part of :class:`~kgnav.systems.azhp.agent.AZHPAgent`."""

    model: AZHPModel
    cfg: AZHPConfig
    device: torch.device
    encoder: HashingEncoder
    labels: Tensor
    episodes: dict[int, EpisodeMemory]
    _instruction_cache: dict[str, tuple[Tensor, NDArray[np.float32]]]
    _encoded: dict[int, tuple[tuple[int, int], ...]]
    _memory: Tensor
    _sentence: Tensor
    _lengths: Tensor
    _graph: EncodedGroup | None

    def _tokens(self, instruction: str) -> tuple[Tensor, NDArray[np.float32]]:
        """The instruction's token vectors and each label's match to it (computed once per instruction text)."""
        hit = self._instruction_cache.get(instruction)
        if hit is not None:
            return hit
        _, vectors = self.encoder.encode_tokens(instruction)
        if not len(vectors):
            vectors = np.zeros((1, self.cfg.text_dim), np.float32)
        tokens = torch.tensor(vectors, dtype=torch.float32, device=self.device)
        match = (self.labels @ tokens.T).max(dim=1).values.clamp(min=0)  # max cosine to any token (unit vectors)
        if len(self._instruction_cache) >= 4096:  # a bound for long runs over many instructions
            self._instruction_cache.clear()
        self._instruction_cache[instruction] = hit = (tokens, match.cpu().numpy())
        return hit

    def _instructions(self, slots: Sequence[int]) -> tuple[Tensor, Tensor, Tensor, list[tuple[Tensor, Tensor]] | None]:
        """The slots' instructions, padded, with each navigator layer's cross-attention keys and values.

        Returns token features I, sentence features Î, the token mask and the keys and values (``None``:
        the navigator projects them).

        Without gradients (rollouts, evaluation) each episode's instruction is encoded and projected once,
        when it first decides, and kept while the weights stay unchanged (their versions are checked). With
        gradients, the episodes deciding together are encoded and projected in one call with its graph,
        which their later decisions index (the episodes of a training update, until the optimizer changes
        the weights or a slot starts an episode): the gradients of ``token_in`` and the projections then
        flow through one graph instead of one per decision. A backward between two decisions of an episode
        without a weight update frees that graph; call :meth:`release` after such a backward.
        """
        if torch.is_grad_enabled():
            return self._grouped(slots)
        version = self._weights_version()
        stale = [s for s in slots if self._encoded.get(s) != version]
        if stale:
            tokens, sentence, mask = self._encode(stale)
            kv = torch.cat([tokens, *(t for pair in self.model.navigator.memory(tokens) for t in pair)], dim=-1)
            self._grow(max(stale) + 1, kv.shape[1], kv.shape[-1])
            for r, (s, k) in enumerate(zip(stale, mask.sum(1).tolist(), strict=True)):
                self._memory[s, :k] = kv[r, :k]
                self._memory[s, k:] = 0.0
                self._sentence[s] = sentence[r]
                self._lengths[s] = k
                self._encoded[s] = version
        first = slots[0]
        contiguous = list(slots) == list(range(first, first + len(slots)))
        rows = slice(first, first + len(slots)) if contiguous else torch.tensor(slots, device=self.device)
        lengths = self._lengths[rows]  # a slice is a view: no copy of the buffers
        length = int(lengths.max())
        kv = self._memory[rows, :length]
        token_mask = torch.arange(length, device=self.device) < lengths[:, None]
        d = self.cfg.dim
        tokens, *rest = (kv[..., j * d : (j + 1) * d] for j in range(kv.shape[-1] // d))
        memory = [(rest[2 * j], rest[2 * j + 1]) for j in range(len(rest) // 2)]
        return tokens, self._sentence[rows], token_mask, memory

    def _weights_version(self) -> tuple[tuple[int, int], ...]:
        """The identities and versions of the weights an encoded instruction depends on.

        Those are ``token_in``'s and each navigator layer's cross-attention in-projection (its key and value
        rows); new tensors or in-place updates change the result. They are looked up on every call, so a
        replaced module or parameter is seen too.
        """
        weights = [*self.model.token_in.parameters()]
        for layer in self.model.navigator.layers:
            attention = layer.multihead_attn
            assert isinstance(attention, nn.MultiheadAttention)
            weights += [w for w in (attention.in_proj_weight, attention.in_proj_bias) if w is not None]
        return tuple((id(w), w._version) for w in weights)

    def _grouped(self, slots: Sequence[int]) -> tuple[Tensor, Tensor, Tensor, list[tuple[Tensor, Tensor]]]:
        """:meth:`_instructions` with gradients: the slots' rows of their group's encoding (made if missing)."""
        version, group = self._weights_version(), self._graph
        if (
            group is None
            or group.version != version
            or any(group.episodes.get(s) is not self.episodes[s] for s in slots)
        ):
            tokens, sentence, mask = self._encode(slots)
            memory = self.model.navigator.memory(tokens)
            episodes, rows = {s: self.episodes[s] for s in slots}, {s: r for r, s in enumerate(slots)}
            self._graph = EncodedGroup(version, episodes, rows, tokens, sentence, mask, memory)
            return tokens, sentence, mask, memory
        at = [group.rows[s] for s in slots]
        if at == list(range(len(group.rows))):
            return group.tokens, group.sentence, group.mask, group.memory
        index = torch.tensor(at, device=self.device)
        mask = group.mask.index_select(0, index)
        length = int(mask.sum(1).max())  # padded to these slots' longest instruction, as encoding them would

        def cut(t: Tensor) -> Tensor:
            return t.index_select(0, index)[:, :length]

        memory = [(cut(k), cut(v)) for k, v in group.memory]
        return cut(group.tokens), group.sentence.index_select(0, index), mask[:, :length], memory

    def release(self) -> None:
        """Forget the instructions encoded with gradients (after a backward within episodes: :meth:`_instructions`)."""
        self._graph = None

    def _encode(self, slots: Sequence[int]) -> tuple[Tensor, Tensor, Tensor]:
        """The slots' instructions through ``token_in``: token features, sentence features, token mask (padded)."""
        eps = [self.episodes[s] for s in slots]
        raw = pad_sequence([ep.tokens for ep in eps], batch_first=True)
        lengths = torch.tensor([len(ep.tokens) for ep in eps], device=self.device)
        token_mask = torch.arange(raw.shape[1], device=self.device) < lengths[:, None]
        tokens, sentence = self.model.encode_instruction(raw, token_mask)
        return tokens, sentence, token_mask

    def _grow(self, slots: int, length: int, width: int) -> None:
        """Make the per-slot instruction buffers hold ``slots`` slots of ``length`` tokens."""
        have_s, have_l = self._memory.shape[:2]
        if slots <= have_s and length <= have_l:
            return
        s, n = max(slots, have_s), max(length, have_l)
        memory = torch.zeros(s, n, width, device=self.device)
        memory[:have_s, :have_l] = self._memory
        sentence = torch.zeros(s, self.cfg.dim, device=self.device)
        sentence[:have_s] = self._sentence
        lengths = torch.zeros(s, dtype=torch.long, device=self.device)
        lengths[:have_s] = self._lengths
        self._memory, self._sentence, self._lengths = memory, sentence, lengths
