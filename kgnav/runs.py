"""What a run folder says about itself, read without torch (``config.json``'s ``system`` and ``command``).

A run folder written by ``kgnav train <system>`` records the system's name in ``config.json``; commands
that take ``--checkpoint RUN`` read it to pick the planner, and every loader reads it to refuse another
system's run. It records the typed configuration of the command that started it too (``command``), so
that a resume with another configuration is refused before anything is built.
"""

from __future__ import annotations

import json
from contextvars import ContextVar
from pathlib import Path
from typing import Any

__all__ = ["COMMAND", "run_command", "run_folder", "run_system"]

COMMAND: ContextVar[dict[str, Any] | None] = ContextVar("kgnav_command", default=None)
"""The typed configuration of the ``kgnav train`` command now training (JSON values; ``None``: a library
call); the training loop records it in the run's ``config.json`` as ``command``."""


def run_folder(checkpoint: str | Path) -> Path:
    """The run folder of a checkpoint: the path itself if it is a folder, else the folder holding it."""
    path = Path(checkpoint)
    return path if path.is_dir() else path.parent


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


def run_command(folder: str | Path) -> dict[str, Any] | None:
    """The configuration ``config.json`` records for the command that started the run (``None``: none)."""
    config = Path(folder) / "config.json"
    if not config.is_file():
        return None
    try:
        recorded = json.loads(config.read_text()).get("command")
    except (ValueError, AttributeError, OSError):
        return None
    return recorded if isinstance(recorded, dict) else None
