"""Checkpoint files of learned models: atomic saving and loading next to the models they hold.

A checkpoint is a ``torch.save`` dictionary with at least ``"config"`` (the model's config as a dict) and
``"model"`` (its ``state_dict``); trainers add the optimizer, RNG states and their position.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from kgnav.errors import DataNotFound

from .azhp import AZHPConfig, AZHPModel

__all__ = ["checkpoint_path", "load_model", "read_checkpoint", "save_checkpoint"]


def checkpoint_path(checkpoint: str | Path) -> Path:
    """The checkpoint file of a file name or of a run folder (its ``checkpoint.pt``)."""
    path = Path(checkpoint)
    return path / "checkpoint.pt" if path.is_dir() else path


def read_checkpoint(checkpoint: str | Path, what: str = "checkpoint", device: str = "cpu") -> dict[str, Any]:
    """The dictionary saved in a checkpoint file (or a run folder's ``checkpoint.pt``).

    Raises:
        DataNotFound: If there is no such file.
    """
    path = checkpoint_path(checkpoint)
    if not path.is_file():
        raise DataNotFound(path, what=what, fix="train one with `kgnav train ... --out DIR`")
    state: dict[str, Any] = torch.load(path, map_location=device, weights_only=False)
    return state


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` to ``path`` atomically (a reader never sees half a file)."""
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load_model(checkpoint: str | Path, device: str = "cpu") -> AZHPModel:
    """The AZHP model of a checkpoint file (or of a run folder's ``checkpoint.pt``), on ``device``."""
    state = read_checkpoint(checkpoint, what="AZHP checkpoint", device=device)
    model = AZHPModel(AZHPConfig(**state["config"]))
    model.load_state_dict(state["model"])
    return model.to(device)
