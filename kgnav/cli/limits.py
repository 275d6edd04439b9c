"""Bounds the command line checks before any work starts."""

from __future__ import annotations

__all__ = ["MAX_EPISODES"]

MAX_EPISODES = 1_000_000
"""The most episodes one ``kgnav run`` or ``kgnav train`` generates or rolls out.

Episode tables are allocated up front (a billion would ask for 7.45 GiB before the first step); a larger
study is several runs with different ``--seed``.
"""
