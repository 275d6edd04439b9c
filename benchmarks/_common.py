"""Helpers shared by the benchmark scripts: timing medians, peak memory, tables, data location."""

from __future__ import annotations

import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from kgnav.paths import data_root


def require_data(sub: str) -> Path:
    """The real-data folder ``sub``, or exit with a message saying where it should be."""
    path = data_root() / sub
    if not path.exists():
        sys.exit(f"benchmark needs real data at {path}; set KGNAV_DATA to the folder holding {sub}")
    return path


def measure(fn: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """Median wall seconds over ``repeats`` runs, and peak traced memory (MiB) of one extra run."""
    times = []
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return statistics.median(times), peak / 2**20, result


def table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A plain aligned text table."""
    cells = [[str(h) for h in header]] + [[f"{c:.4g}" if isinstance(c, float) else str(c) for c in r] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
