"""SF-ODNav's grid-world layouts and named regions, as plain data (the CLI lists them without imports)."""

from __future__ import annotations

__all__ = ["ENV1_ROWS", "ENV2_842_ROWS", "ENV2_ROWS", "LAYOUTS", "REGIONS"]

# SF-ODNav Sec. IV: environment 1 has 46 rows of 6-27 cells (592 cells, 2,368 states); rows 1-14 hold
# 1,320 states and rows 15-46 hold 1,048 (Sec. IV-C), which these row lengths respect.
ENV1_ROWS = (27, 26, 25, 25, 24, 24, 24, 23, 23, 23, 22, 22, 21, 21) + (9,) * 6 + (10, 6) + (8,) * 24
# Environment 2: the paper's text gives rows 1-30 of 27 cells and rows 31-32 of 16, yet 844 cells
# (3,376 states), and splits it into E2 (columns 1-16, 2,048 states) and E3 (columns 17-27, 1,328
# states). Those totals add up only with 17 cells in rows 31-32 (30*27 + 2*17 = 844; E2 = 32*16 cells;
# E3 = 30*11 + 2 cells), so that is our reading; "env2-842" keeps the literal 16.
ENV2_ROWS = (27,) * 30 + (17,) * 2
ENV2_842_ROWS = (27,) * 30 + (16,) * 2
LAYOUTS = {"env1": ENV1_ROWS, "env2": ENV2_ROWS, "env2-842": ENV2_842_ROWS}
REGIONS: dict[str, tuple[str, tuple[int, int] | None, tuple[int, int] | None]] = {
    "X1": ("env1", (1, 14), None),  # Sec. IV-C: rows 1-14, 1,320 states
    "X2": ("env1", (15, 46), None),  # rows 15-46, 1,048 states
    "E1": ("env1", None, None),  # Sec. IV-D: the first environment
    "E2": ("env2", None, (1, 16)),  # the forest area: columns 1-16, 2,048 states
    "E3": ("env2", None, (17, 27)),  # the grassland area: columns 17-27, 1,328 states
    "tiny": ("env1", (41, 46), None),  # ours: env1's last six rows, 48 cells, 192 states (the can-learn probe)
}
"""SF-ODNav's named regions (and our ``tiny``): (world, 1-based inclusive rows, columns)."""
