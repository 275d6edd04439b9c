"""Run folders of learned systems: atomic writing and safe reading of what a trained model needs.

A run folder (``kgnav train <system> --out RUN``) holds

- ``config.json``: the system's name, the kgnav version and the full configuration;
- ``weights.safetensors``: the model's tensors (``safetensors``: no pickle, so an untrusted run cannot run
  code when it is loaded), with a JSON header entry ``kgnav`` holding what a loader needs beside them (the
  system, the model's config, the run's comparable configuration, the update reached and the budget);
- ``state.pt``: what an exact resume needs (optimizer, RNG states, the learner's cursor), read with
  ``torch.load(weights_only=True)``;
- ``log.csv``, one row per update;
- ``COMPLETE``, written last, once the whole budget is trained: a loader refuses a run without it (one that
  was stopped, cut by ``--minutes``, or is still training) unless told ``allow_partial``.

Every file is written under a temporary name, flushed to disk and renamed, so a reader (or a crash) never
sees half a file.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import torch
from torch import Tensor

from kgnav.errors import ConfigError, DataFormatError, DataNotFound
from kgnav.runs import run_folder, run_system

__all__ = [
    "COMPLETE",
    "STATE",
    "WEIGHTS",
    "checkpoint_path",
    "claim_run",
    "inspect_run",
    "mark_complete",
    "read_checkpoint",
    "read_run",
    "read_weights",
    "run_system",
    "save_checkpoint",
    "save_weights",
    "with_prefix",
    "write_atomic",
]

WEIGHTS = "weights.safetensors"
STATE = "state.pt"
COMPLETE = "COMPLETE"


def checkpoint_path(checkpoint: str | Path) -> Path:
    """The resume state of a run folder (its ``state.pt``), or the file itself."""
    path = Path(checkpoint)
    return path / STATE if path.is_dir() else path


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
            fix=f"a `kgnav train {system}` run: this one is a `kgnav train {recorded}` run",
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


def save_weights(path: Path, tensors: Mapping[str, Tensor], meta: Mapping[str, Any]) -> None:
    """Write ``tensors`` (a ``state_dict``) and the JSON-able ``meta`` to a safetensors file, atomically.

    Tensors are copied to the CPU as contiguous, unshared blocks (safetensors stores no views).
    """
    data = {name: t.detach().to("cpu").clone().contiguous() for name, t in tensors.items()}
    blob = _safetensors().save(data, metadata={"kgnav": json.dumps(dict(meta), default=str)})
    write_atomic(path, lambda fh: fh.write(blob))


def mark_complete(folder: Path, meta: Mapping[str, Any]) -> None:
    """Write the run's ``COMPLETE`` marker (last, after every other file)."""
    text = json.dumps(dict(meta), default=str).encode()
    write_atomic(folder / COMPLETE, lambda fh: fh.write(text))


def with_prefix(tensors: Mapping[str, Tensor], prefix: str) -> dict[str, Tensor]:
    """The tensors whose names start with ``prefix``, the prefix dropped (one module of a bundle)."""
    return {name[len(prefix) :]: t for name, t in tensors.items() if name.startswith(prefix)}


def _safetensors() -> Any:
    import safetensors.torch

    return safetensors.torch


def inspect_run(
    run: str | Path,
    what: str = "model",
    system: str | None = None,
    allow_partial: bool = False,
) -> dict[str, Any]:
    """The ``kgnav`` header of a run's weights, after every check :func:`read_weights` makes but the tensors.

    Reads the file's header only (a few kB), so a command can refuse a bad run before it builds anything.

    Raises:
        DataNotFound: If there is no weights file (naming what the folder holds instead).
        DataFormatError: If the file is not a safetensors file kgnav wrote (empty, truncated, text, ...).
        ConfigError: If the run is another system's, or is incomplete and ``allow_partial`` is off.
    """
    return _open_run(run, what, system, allow_partial, tensors=False)[1]


def read_weights(
    run: str | Path,
    what: str = "model",
    device: str = "cpu",
    system: str | None = None,
    allow_partial: bool = False,
) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """The tensors and the ``kgnav`` header of a run folder's ``weights.safetensors`` (or of that file).

    Raises:
        DataNotFound: If there is no weights file (naming what the folder holds instead).
        DataFormatError: If the file is not a safetensors file kgnav wrote (empty, truncated, text, ...).
        ConfigError: If the run is another system's, or is incomplete and ``allow_partial`` is off.
    """
    tensors, meta = _open_run(run, what, system, allow_partial, tensors=True)
    return {name: tensors[name].to(device) for name in sorted(tensors)}, meta  # the file's map has no order


def _open_run(
    run: str | Path, what: str, system: str | None, allow_partial: bool, tensors: bool
) -> tuple[dict[str, Tensor], dict[str, Any]]:
    path = Path(run)
    folder = run_folder(path)
    weights = path / WEIGHTS if path.is_dir() else path
    _check_system(folder, system)
    if not weights.is_file():
        found = sorted(p.name for p in folder.iterdir())[:6] if folder.is_dir() else []
        older = {"checkpoint.pt", "model.pt"} & set(found)
        raise DataNotFound(
            weights,
            what=what,
            fix=f"give a run folder written by `kgnav train` (this one holds {', '.join(found) or 'nothing'}"
            + ("; checkpoint.pt / model.pt are the files of an older kgnav: train the run again)" if older else ")"),
        )
    try:
        with weights.open("rb") as fh:
            (size,) = struct.unpack("<Q", fh.read(8))
            header = json.loads(fh.read(min(size, 100_000_000)))
            meta = json.loads(header.get("__metadata__", {}).get("kgnav", "{}"))
            end = max((v["data_offsets"][1] for k, v in header.items() if k != "__metadata__"), default=0)
            if 8 + size + end != weights.stat().st_size:
                raise ValueError(f"{weights.stat().st_size} bytes where its header lays out {8 + size + end}")
            loaded: dict[str, Tensor] = {}
            if tensors:
                fh.seek(0)
                loaded = _safetensors().load(fh.read())
    except Exception as err:  # struct, JSON and safetensors each raise their own type for a bad file
        reason = str(err).strip().splitlines()[0][:160] if str(err).strip() else type(err).__name__
        raise DataFormatError(
            f"not a readable {what} ({weights.stat().st_size} bytes; {reason})",
            source=weights,
            fix="give a run folder written by `kgnav train` (an interrupted copy is truncated: copy it again, "
            "or train anew)",
        ) from None
    if not isinstance(meta, dict):
        raise DataFormatError(f"not a {what}: its kgnav header is not an object", source=weights)
    _check_system(folder, system, meta)
    if not allow_partial and not (folder / COMPLETE).is_file():
        reached, budget = meta.get("iteration", "?"), meta.get("budget", "?")
        raise ConfigError(
            "checkpoint",
            str(run),
            fix=f"a finished run: this one is incomplete, its last update {reached} of {budget} (stopped, cut by "
            "--minutes or still training); finish it with the same `kgnav train` command, or pass --allow-partial",
        )
    return loaded, meta


def read_run(
    run: str | Path,
    what: str = "model",
    device: str = "cpu",
    system: str | None = None,
    allow_partial: bool = False,
) -> dict[str, Any]:
    """A run's ``kgnav`` header with its tensors under ``"model"`` (:func:`read_weights`)."""
    tensors, meta = read_weights(run, what=what, device=device, system=system, allow_partial=allow_partial)
    return {**meta, "model": tensors}
