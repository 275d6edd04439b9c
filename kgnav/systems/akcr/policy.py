"""Building, saving and loading AKCR-AH models, and the batched policy that training and the agent share.

:func:`knowledge_inputs` assembles what :class:`~kgnav.systems.akcr.model.AKCRModel` is built from: the env's label and
room vocabularies, the 1,600 VG classes (shared ``vg1600_bottomup``), the ConceptNet household dumps (shared
``aloof_conceptnet56_household`` and ``_more``), the Matterport3D category mapping (labels → classes), text
features of labels, graph nodes and instruction tokens (the hashing encoder by default), and A_R's initial
value from the room transitions of training houses' doors. Missing files raise
:class:`~kgnav.errors.DataNotFound` with the path and the fix.

:class:`AKCRPolicy` runs the model for a batch of episodes in lock-step (one ``decide`` per step), keeping
each episode's instruction encoding, hidden state and memory bank. :class:`SlotPolicy` does the same for
episodes that start and end at their own times (the agent's slots, ``kgnav run --lockstep``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from kgnav.contract import TaskSpec
from kgnav.errors import ConfigError
from kgnav.paths import data_root
from kgnav.systems.akcr.inputs import KnowledgeInputs, Memory, Visits
from kgnav.systems.akcr.model import AKCRConfig, AKCRModel
from kgnav.text import TextEncoder, make_encoder

__all__ = ["AKCRPolicy", "DataPaths", "SlotPolicy", "check_vocabulary", "knowledge_inputs", "load_akcr", "save_akcr"]


@dataclass(frozen=True)
class DataPaths:
    """Where the knowledge files are (the shared data's ``knowledge/`` folder by default)."""

    knowledge: str = ""

    @property
    def root(self) -> Path:
        """The knowledge folder."""
        return Path(self.knowledge) if self.knowledge else data_root() / "knowledge"


@lru_cache(maxsize=2)
def _graphs(root: str, top_k: int) -> Any:
    from kgnav.knowledge.detector_graphs import build_detector_graphs, load_conceptnet_dumps, load_detector_vocabulary

    vocab = load_detector_vocabulary(Path(root) / "vg1600_bottomup" / "objects_vocab.txt")
    kg = load_conceptnet_dumps(root)
    return vocab, build_detector_graphs(vocab, kg, top_k=top_k)


def room_transition_prior(scenes: Iterable[Any], rooms: Sequence[str]) -> NDArray[np.float64]:
    """Row-normalised room-to-room transitions through the doors of ``scenes`` (A_R's initial value)."""
    from kgnav.knowledge.priors import room_transitions

    pairs = [[(s.rooms[a].kind, s.rooms[b].kind) for _, _, a, b in s.doors] for s in scenes]
    prior = room_transitions(pairs, rooms=list(rooms), alpha=1.0)
    counts = prior.counts + prior.alpha
    out: NDArray[np.float64] = counts / counts.sum(axis=1, keepdims=True)
    return out


def knowledge_inputs(
    labels: Sequence[str],
    rooms: Sequence[str],
    *,
    scenes: Iterable[Any] = (),
    paths: DataPaths | None = None,
    encoder: TextEncoder | str = "hashing",
    top_k: int = 5,
) -> tuple[KnowledgeInputs, dict[str, Any]]:
    """The model's inputs for an env vocabulary, and a report (unmapped labels, isolated classes, sizes)."""
    from kgnav.knowledge.detector_graphs import map_labels
    from kgnav.knowledge.placement import read_category_mapping

    root = (paths or DataPaths()).root
    vocab, graphs = _graphs(str(root), top_k)
    mapping = read_category_mapping(root / "matterport3d_metadata" / "category_mapping.tsv")
    label_map = map_labels(labels, vocab, mapping)
    enc = make_encoder(encoder) if isinstance(encoder, str) else encoder
    scenes = list(scenes)
    transitions = (
        room_transition_prior(scenes, rooms) if scenes else np.full((len(rooms),) * 2, 1.0 / max(1, len(rooms)))
    )
    inputs = KnowledgeInputs(
        labels=tuple(labels),
        rooms=tuple(rooms),
        label_features=enc.encode_labels(list(labels)),
        label_classes=label_map.classes,
        node_features=enc.encode_labels(graphs.nodes),
        external=graphs.external,
        internal=graphs.internal,
        room_transitions=transitions,
        token_dim=enc.dim,
    )
    report = {
        "labels": len(labels),
        "unmapped_labels": label_map.unmapped,
        "classes": len(graphs.classes),
        "external_nodes": len(graphs.nodes),
        "external_nnz": int(graphs.external.nnz),
        "isolated_classes": len(graphs.isolated),
        "matched_classes": graphs.matched,
    }
    return inputs, report


def check_vocabulary(saved: dict[str, Any], task: TaskSpec, where: str) -> None:
    """Refuse a checkpoint whose label vocabulary or room set differs from the env's (naming both)."""
    for key, env_side in (("labels", task.vocabulary.labels), ("rooms", task.vocabulary.rooms)):
        mine = tuple(saved[key])
        if mine != tuple(env_side):
            extra = sorted(set(mine) ^ set(env_side))[:5]
            raise ConfigError(
                f"checkpoint {key}",
                f"{len(mine)} in {where}, {len(env_side)} in the env",
                fix=f"train on this env's vocabulary (they differ in e.g. {extra})",
            )


def save_akcr(folder: Path, model: AKCRModel, extra: dict[str, Any] | None = None) -> Path:
    """Write ``model`` as a complete AKCR-AH run folder (``weights.safetensors`` and ``COMPLETE``).

    The weights' header holds the config, the vocabularies and ``extra``; :func:`load_akcr` reads it back.
    (``kgnav train akcr`` writes the same files through the training loop.)
    """
    from kgnav.nn.checkpoint import WEIGHTS, mark_complete, save_weights

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    meta = {
        "system": "akcr",
        "config": model.config.to_dict(),
        "labels": list(model.inputs.labels),
        "rooms": list(model.inputs.rooms),
        **(extra or {}),
    }
    save_weights(folder / WEIGHTS, model.state_dict(), meta)
    mark_complete(folder, {"system": "akcr"})
    return folder


def load_akcr(
    checkpoint: str | Path, device: str = "cpu", paths: DataPaths | None = None, allow_partial: bool = False
) -> tuple[AKCRModel, dict[str, Any]]:
    """A trained model from a ``kgnav train akcr`` run folder, and its weights' header."""
    from kgnav.errors import ConfigError
    from kgnav.nn.checkpoint import read_run

    saved = read_run(checkpoint, what="AKCR-AH model", device=device, system="akcr", allow_partial=allow_partial)
    if not {"config", "labels", "rooms"} <= set(saved) or "variant" not in saved["config"]:
        raise ConfigError("checkpoint", str(checkpoint), fix="a run folder of `kgnav train akcr`")
    # runs saved before the routed path, and before the revisit features
    config = AKCRConfig(**{"knowledge_path": "paper", "revisits": False, **saved["config"]})
    inputs, _ = knowledge_inputs(saved["labels"], saved["rooms"], paths=paths, top_k=config.top_k)
    model = AKCRModel(config, inputs).to(device)
    model.load_state_dict(saved["model"])
    model.eval()
    return model, saved


class AKCRPolicy:
    """The model over a batch of lock-step episodes: per-episode language, hidden state and memory.

    Args:
        model: The network.
        encoder: Text encoder of the instruction tokens (the one the model's inputs used).
    """

    def __init__(self, model: AKCRModel, encoder: TextEncoder | str = "hashing") -> None:
        self.model = model
        self.encoder = make_encoder(encoder) if isinstance(encoder, str) else encoder
        self._tokens: dict[str, NDArray[np.float32]] = {}
        self.words: tuple[Tensor, Tensor, Tensor] | None = None
        self.h = torch.zeros(0)
        self.memory = Memory()
        self.external: list[Tensor] | None = None
        self.rows: list[int] = []
        self.visits = Visits()

    def tokens(self, text: str) -> NDArray[np.float32]:
        """Token embeddings of an instruction (cached: ASKNAV repeats its instructions)."""
        if text not in self._tokens:
            self._tokens[text] = self.encoder.encode_tokens(text)[1].astype(np.float32)
        return self._tokens[text]

    def begin(self, instructions: Sequence[str], external: list[Tensor] | None = None) -> None:
        """Start a batch: encode the instructions, reset h and the memory; ``external`` reuses a GCN forward."""
        m = self.model
        self.external = external if external is not None else m.external_features()
        self.words = m.encode_instructions([self.tokens(t) for t in instructions])
        self.h = m.initial_state(len(instructions))
        self.memory = Memory()
        self.rows = list(range(len(instructions)))
        self.visits = Visits()

    def step(self, rows: Sequence[int], observations: list[dict[str, Any]]) -> dict[str, Tensor]:
        """One decision for the batch rows ``rows`` (a shrinking subset as episodes end)."""
        assert self.words is not None
        rows = list(rows)
        if rows != self.rows:  # some episodes ended: keep the others' state
            keep = torch.as_tensor([self.rows.index(r) for r in rows], device=self.model.device)
            self.h, self.memory = self.h[keep], self.memory.select(keep)
            self.words = (self.words[0][keep], self.words[1][keep], self.words[2][keep])
            self.rows = rows
        if self.model.revisits:
            observations = [self.visits.see(r, o) for r, o in zip(rows, observations, strict=True)]
        x = self.model.featurise(observations)
        out = self.model.step(x, self.words, self.h, self.memory, self.external)
        self.h = out["h"]
        return out


class SlotPolicy:
    """The model over slots whose episodes start and end independently (one batched forward per step).

    Each slot keeps its instruction encoding, hidden state, step and its entries of a shared memory bank
    (:class:`~kgnav.systems.akcr.inputs.Memory` with ``valid`` and ``row_steps``): a slot decides as it
    would alone. Columns of the bank that no running slot owns any more are dropped.

    Args:
        model: The network (in eval mode, under ``torch.no_grad``).
        external: The external GCN's layers (computed once: they depend on the parameters only).
    """

    def __init__(self, model: AKCRModel, external: list[Tensor] | None) -> None:
        self.model, self.external = model, external
        self.encoder = AKCRPolicy(model)  # its instruction-token cache
        self.visits = Visits()
        self.words: list[tuple[Tensor, Tensor, Tensor]] = []
        dev, hidden = model.device, model.config.hidden
        self.h = torch.zeros(0, hidden, device=dev)
        self.memory = Memory()
        self.memory.valid = torch.zeros(0, 0, dtype=torch.bool, device=dev)
        self.memory.row_steps = torch.zeros(0, dtype=torch.long, device=dev)
        if model.config.policy == "memory":
            self.memory.layers = [torch.zeros(0, 0, hidden, device=dev) for _ in model.decoder]
        else:
            self.memory.lstm = (torch.zeros(0, hidden, device=dev), torch.zeros(0, hidden, device=dev))

    def _grow(self, slots: int) -> None:
        extra = slots - self.h.shape[0]
        if extra <= 0:
            return
        m, dev = self.memory, self.model.device
        assert m.valid is not None and m.row_steps is not None

        def pad(x: Tensor) -> Tensor:
            return torch.cat([x, x.new_zeros((extra, *x.shape[1:]))])

        self.h = pad(self.h)
        m.valid, m.row_steps = pad(m.valid), pad(m.row_steps)
        m.layers = [None if x is None else pad(x) for x in m.layers]
        if m.lstm is not None:
            m.lstm = (pad(m.lstm[0]), pad(m.lstm[1]))
        empty = (
            torch.zeros(1, self.model.config.width, device=dev),
            torch.ones(1, dtype=torch.bool),
            torch.zeros(1, self.model.inputs.token_dim, device=dev),
        )
        self.words += [empty] * extra

    def reset(self, slot: int, instruction: str) -> None:
        """Start an episode in ``slot``: encode its instruction, h = h₀, its memory empty."""
        self._grow(slot + 1)
        m = self.model
        words, pad, unit = m.encode_instructions([self.encoder.tokens(instruction)])
        self.words[slot] = (words[0], pad[0], unit[0])
        self.h[slot] = m.h0
        assert self.memory.valid is not None and self.memory.row_steps is not None
        self.memory.valid[slot] = False
        self.memory.row_steps[slot] = 0
        self.visits.reset(slot)
        if self.memory.lstm is not None:
            self.memory.lstm[0][slot], self.memory.lstm[1][slot] = m.h0, 0.0

    def step(self, slots: Sequence[int], observations: list[dict[str, Any]]) -> Tensor:
        """The logits ``(len(slots), A)`` of the running ``slots``, one batched forward."""
        m, dev = self.model, self.model.device
        rows = torch.as_tensor(list(slots), dtype=torch.long, device=dev)
        words = torch.nn.utils.rnn.pad_sequence([self.words[s][0] for s in slots], batch_first=True)
        pad = torch.nn.utils.rnn.pad_sequence([self.words[s][1].byte() for s in slots], batch_first=True).bool()
        unit = torch.nn.utils.rnn.pad_sequence([self.words[s][2] for s in slots], batch_first=True)
        sub = self.memory.select(rows)
        if m.revisits:
            observations = [self.visits.see(s, o) for s, o in zip(slots, observations, strict=True)]
        out = m.step(m.featurise(observations), (words, pad.to(dev), unit), self.h[rows], sub, self.external)
        self.h[rows] = out["h"]
        self._merge(rows, sub)
        logits: Tensor = out["logits"]
        return logits

    def _merge(self, rows: Tensor, sub: Memory) -> None:
        """Write the stepped rows' bank back: one new column, the others' entries in it invalid."""
        m = self.memory
        assert m.valid is not None and m.row_steps is not None and sub.row_steps is not None
        if sub.valid is not None and sub.valid.shape[1] > m.valid.shape[1]:  # a memory transformer's new column

            def widen(full: Tensor, part: Tensor) -> Tensor:
                out = torch.cat([full, full.new_zeros((full.shape[0], 1, *full.shape[2:]))], dim=1)
                out[rows] = part
                return out

            m.layers = [widen(f, p) for f, p in zip(m.layers, sub.layers, strict=True)]  # type: ignore[arg-type]
            m.valid = widen(m.valid, sub.valid)
            keep = m.valid.any(dim=0)
            first = int(keep.nonzero()[0]) if bool(keep.any()) else m.valid.shape[1]
            if first:  # columns no slot owns any more
                m.valid = m.valid[:, first:]
                m.layers = [x[:, first:] for x in m.layers]  # type: ignore[index]
        if sub.lstm is not None and m.lstm is not None:
            m.lstm[0][rows], m.lstm[1][rows] = sub.lstm
        m.row_steps[rows] = sub.row_steps
