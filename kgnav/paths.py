"""Where kgnav finds optional real data and its shipped knowledge.

Real data (Matterport3D connectivity, R2R / REVERIE annotations, knowledge dumps) is never bundled; it
is read from ``$KGNAV_DATA`` or, by default, ``../shared/data`` beside the repository checkout.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["REPO_ROOT", "data_root", "knowledge_root"]

REPO_ROOT = Path(__file__).resolve().parent.parent


def data_root() -> Path:
    """The real-data folder: ``$KGNAV_DATA`` if set, else ``<repo>/../shared/data``."""
    env = os.environ.get("KGNAV_DATA")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data"


def knowledge_root() -> Path:
    """The shipped default knowledge base.

    ``$KGNAV_KNOWLEDGE`` if set, else the checkout's ``knowledge/`` folder, else (a non-editable
    install) ``<prefix>/share/kgnav/knowledge``.
    """
    env = os.environ.get("KGNAV_KNOWLEDGE")
    if env:
        return Path(env)
    checkout = REPO_ROOT / "knowledge"
    if checkout.is_dir():
        return checkout
    return Path(sys.prefix) / "share" / "kgnav" / "knowledge"
