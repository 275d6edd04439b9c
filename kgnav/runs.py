"""What a run folder says about itself, read without torch (``config.json``'s ``system``).

A run folder written by ``kgnav train <system>`` records the system's name in ``config.json``; commands
that take ``--checkpoint RUN`` read it to pick the planner, and every loader reads it to refuse another
system's run.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["run_folder", "run_system"]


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
