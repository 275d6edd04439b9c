"""Checkpoint files of learned models: atomic saving and safe loading next to the models they hold.

A checkpoint is a ``torch.save`` dictionary with at least ``"config"`` (the model's config as a dict) and
``"model"`` (its ``state_dict``); trainers add the optimizer, RNG states and their position. It holds
tensors, numbers, strings, lists, tuples and dicts only, and is read with ``torch.load(weights_only=True)``:
an untrusted checkpoint cannot run code. Every file is written under a temporary name, flushed to disk and
renamed, so a reader (or a crash) never sees half a file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import torch

from kgnav.errors import ConfigError, DataFormatError, DataNotFound

from .azhp import AZHPConfig, AZHPModel

__all__ = [
    "checkpoint_path",
    "claim_run",
    "load_model",
    "read_checkpoint",
    "run_system",
    "save_checkpoint",
    "write_atomic",
]


def checkpoint_path(checkpoint: str | Path) -> Path:
    """The checkpoint file of a file name or of a run folder (its ``checkpoint.pt``)."""
    path = Path(checkpoint)
    return path / "checkpoint.pt" if path.is_dir() else path


def run_system(folder: str | Path) -> str | None:
    """The system whose run ``folder`` holds, as its ``config.json`` records it (``None``: none recorded)."""
    config = Path(folder) / "config.json"
    if not config.is_file():
        return None
    try:
        recorded = json.loads(config.read_text()).get("system")
    except (ValueError, AttributeError, OSError):
        return None
    return recorded if isinstance(recorded, str) else None


def claim_run(folder: str | Path, system: str) -> Path:
    """Check that ``folder`` may receive a ``system`` run (new, or a run of the same system); returns it.

    Raises:
        ConfigError: If ``folder`` is a file, or holds another system's run (nothing is touched).
    """
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise ConfigError("out", str(path), fix="a folder for the run (this is a file)")
    other = run_system(path)
    if other is not None and other != system:
        raise ConfigError("out", str(path), fix=f"a new folder: this one holds a `kgnav train {other}` run")
    return path


def _check_system(checkpoint: str | Path, system: str | None, saved: dict[str, Any] | None = None) -> None:
    if system is None:
        return
    path = Path(checkpoint)
    recorded = run_system(path if path.is_dir() else path.parent)
    if saved is not None and isinstance(saved.get("system"), str):
        recorded = saved["system"]
    if recorded is not None and recorded != system:
        raise ConfigError(
            "checkpoint",
            str(checkpoint),
            fix=f"this is a `kgnav train {recorded}` run: run it with --planner {recorded}",
        )


def read_checkpoint(
    checkpoint: str | Path, what: str = "checkpoint", device: str = "cpu", system: str | None = None
) -> dict[str, Any]:
    """The dictionary saved in a checkpoint file (or a run folder's ``checkpoint.pt``).

    With ``system``, a run that records another system (its ``config.json``, or the file itself) is refused.

    Raises:
        DataNotFound: If there is no such file.
        DataFormatError: If the file is not a checkpoint that kgnav wrote (empty, truncated, text, another
            program's pickle, or one that would have to run code to load), naming the file.
        ConfigError: If the run is another system's.
    """
    _check_system(checkpoint, system)
    path = checkpoint_path(checkpoint)
    if not path.is_file():
        raise DataNotFound(path, what=what, fix="train one with `kgnav train ... --out DIR`")
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises half a dozen types for a bad file; each means the same here
        reason = str(err).strip().splitlines()[0][:160] if str(err).strip() else type(err).__name__
        size = path.stat().st_size
        raise DataFormatError(
            f"not a readable {what} ({size} bytes; {reason})",
            source=path,
            fix="give a run folder written by `kgnav train` (an interrupted copy is truncated: "
            "copy it again, or train anew)",
        ) from None
    if not isinstance(state, dict):
        raise DataFormatError(
            f"not a {what}: it holds a {type(state).__name__}, not a dictionary",
            source=path,
            fix="give a run folder written by `kgnav train`",
        )
    _check_system(checkpoint, system, state)
    return state


def write_atomic(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Write a file through ``write(handle)`` under a temporary name, flush it to disk, then rename it.

    A reader sees the old file or the whole new one, never a part, and a crash leaves the old one.
    """
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("wb") as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    try:  # the rename itself reaches the disk with the folder's entry
        folder = os.open(path.parent, os.O_RDONLY)
    except OSError:  # pragma: no cover - a platform without directory handles
        return
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, lambda fh: torch.save(payload, fh))


def load_model(checkpoint: str | Path, device: str = "cpu") -> AZHPModel:
    """The AZHP model of a checkpoint file (or of a run folder's ``checkpoint.pt``), on ``device``."""
    state = read_checkpoint(checkpoint, what="AZHP checkpoint", device=device, system="azhp")
    try:
        config = AZHPConfig(**state["config"])
    except (KeyError, TypeError):
        raise ConfigError("checkpoint", str(checkpoint), fix="a run folder of `kgnav train azhp`") from None
    model = AZHPModel(config)
    model.load_state_dict(state["model"])
    return model.to(device)
