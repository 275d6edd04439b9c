"""Grid worlds with rows of varying length, their (cell, heading) state graph, and A*.

SF-ODNav (Sec. III) discretises an outdoor area into 1.5 m cells laid out in rows of different lengths
(its first environment: 46 rows of 6-27 cells), with four headings per cell and four actions:
forward 1.5 m (0), turn left 90° (1), stay (2), turn right 90° (3). A forward move into a cell that does
not exist is invalid. States are numbered ``cell * 4 + heading``.

Headings: 0 = north (row - 1), 1 = east (column + 1), 2 = south (row + 1), 3 = west (column - 1).

Examples:
    >>> world = GridWorld([3, 3])           # two rows of three cells
    >>> world.num_cells, world.num_states
    (6, 24)
    >>> s = world.state((0, 0), EAST)
    >>> world.cell_of(world.step(s, FORWARD))
    (0, 1)
    >>> world.step(s, LEFT) == world.state((0, 0), NORTH)
    True
    >>> world.step(world.state((0, 0), NORTH), FORWARD) is None  # off the grid: invalid
    True
    >>> len(astar(world, world.state((0, 0), EAST), world.state((1, 2), SOUTH))) - 1
    4
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Sequence
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse import csgraph

from kgnav.errors import ConfigError, NodeNotFound, NoPathError
from kgnav.graph.navgraph import NavGraph

__all__ = [
    "ACTIONS",
    "CELL_SIZE",
    "EAST",
    "FORWARD",
    "LEFT",
    "NORTH",
    "RIGHT",
    "SOUTH",
    "STAY",
    "WEST",
    "GridWorld",
    "SubWorld",
    "astar",
    "heuristic",
]

CELL_SIZE = 1.5
"""Cell side in metres (SF-ODNav Sec. III: "each with a side length of 1.5 meters")."""

FORWARD, LEFT, STAY, RIGHT = 0, 1, 2, 3
"""Action ids as SF-ODNav numbers them (Sec. III: a = 0 forward, 1 left, 3 right, 2 stay)."""
ACTIONS = ("forward", "left", "stay", "right")
NORTH, EAST, SOUTH, WEST = 0, 1, 2, 3
_DELTA = ((-1, 0), (0, 1), (1, 0), (0, -1))


class GridWorld:
    """Cells in rows of varying length, and the deterministic (cell, heading) transition table.

    Args:
        rows: Number of cells in each row, top to bottom.
        offsets: Column of each row's first cell (0 for all rows when omitted).
        cell_size: Cell side in metres.
        name: A name for messages.
    """

    def __init__(
        self,
        rows: Sequence[int],
        offsets: Sequence[int] | None = None,
        cell_size: float = CELL_SIZE,
        name: str = "",
    ) -> None:
        if not rows or any(int(r) < 1 for r in rows):
            raise ConfigError("rows", list(rows), fix="give a positive cell count for every row")
        offsets = list(offsets) if offsets is not None else [0] * len(rows)
        if len(offsets) != len(rows):
            raise ConfigError("offsets", offsets, fix=f"give one offset per row ({len(rows)} rows)")
        if cell_size <= 0:
            raise ConfigError("cell_size", cell_size, fix="cell size must be positive metres")
        self.name = name
        self.rows = [int(r) for r in rows]
        self.offsets = [int(o) for o in offsets]
        self.cell_size = float(cell_size)
        self.cells: NDArray[np.int64] = np.array(
            [(r, o + c) for r, (n, o) in enumerate(zip(self.rows, self.offsets, strict=True)) for c in range(n)],
            dtype=np.int64,
        )
        self.cell_index: dict[tuple[int, int], int] = {(int(r), int(c)): i for i, (r, c) in enumerate(self.cells)}
        self.transitions = self._transitions()

    @property
    def valid(self) -> NDArray[np.bool_]:
        """``(num_states, 4)``: true where an action is valid (every turn and stay; forward into a cell)."""
        return self.transitions >= 0

    @property
    def num_cells(self) -> int:
        """Number of cells."""
        return int(self.cells.shape[0])

    @property
    def num_states(self) -> int:
        """Number of (cell, heading) states: four per cell."""
        return 4 * self.num_cells

    def state(self, cell: tuple[int, int], heading: int) -> int:
        """State id of ``(row, column)`` facing ``heading``."""
        if cell not in self.cell_index:
            raise NodeNotFound(
                cell, where=f"grid {self.name!r}" if self.name else "the grid", fix="use (row, column) of a cell"
            )
        return self.cell_index[cell] * 4 + heading % 4

    def cell_of(self, state: int) -> tuple[int, int]:
        """``(row, column)`` of a state."""
        r, c = self.cells[state // 4]
        return int(r), int(c)

    def heading_of(self, state: int) -> int:
        """Heading of a state."""
        return state % 4

    def step(self, state: int, action: int) -> int | None:
        """The state after ``action``, or ``None`` when the move leaves the grid (invalid)."""
        nxt = int(self.transitions[state, action])
        return None if nxt < 0 else nxt

    def _transitions(self) -> NDArray[np.int64]:
        table = np.full((self.num_states, 4), -1, dtype=np.int64)
        for i, (r, c) in enumerate(self.cells):
            for h in range(4):
                s = 4 * i + h
                dr, dc = _DELTA[h]
                ahead = self.cell_index.get((int(r) + dr, int(c) + dc))
                table[s, FORWARD] = -1 if ahead is None else 4 * ahead + h
                table[s, LEFT] = 4 * i + (h - 1) % 4
                table[s, RIGHT] = 4 * i + (h + 1) % 4
                table[s, STAY] = s
        return table

    @cached_property
    def state_graph(self) -> sp.csr_matrix:
        """Directed unit-cost adjacency over states (forward and turns; stay is no edge)."""
        src = np.repeat(np.arange(self.num_states), 3)
        dst = self.transitions[:, [FORWARD, LEFT, RIGHT]].reshape(-1)
        keep = dst >= 0
        return sp.csr_matrix((np.ones(int(keep.sum())), (src[keep], dst[keep])), shape=(self.num_states,) * 2)

    @cached_property
    def step_distances(self) -> NDArray[np.float64]:
        """``(S, S)`` fewest actions between states (BFS on :attr:`state_graph`; ``inf`` if unreachable)."""
        out: NDArray[np.float64] = csgraph.shortest_path(self.state_graph, method="D", directed=True, unweighted=True)
        return out

    def cell_graph(self) -> NavGraph:
        """The 4-connected cell graph as a :class:`NavGraph` (x = column, y = −row, metres)."""
        ids = [f"{r},{c}" for r, c in self.cells]
        pos = np.column_stack([self.cells[:, 1], -self.cells[:, 0], np.zeros(self.num_cells)]) * self.cell_size
        pairs = [
            (i, self.cell_index[(int(r) + dr, int(c) + dc)])
            for i, (r, c) in enumerate(self.cells)
            for dr, dc in ((0, 1), (1, 0))
            if (int(r) + dr, int(c) + dc) in self.cell_index
        ]
        return NavGraph.from_edges(ids, pos, np.array(pairs, dtype=np.int64).reshape(-1, 2), name=self.name)


def _turns(a: int, b: int) -> int:
    d = abs(a - b) % 4
    return min(d, 4 - d)


def heuristic(world: GridWorld, state: int, goal: int) -> int:
    """An admissible lower bound on the actions from ``state`` to ``goal``.

    Manhattan distance in cells (each forward move changes one coordinate by one), plus the fewest
    90° turns that face every direction the agent must move in (in some order) and end at the goal
    heading: every path must face each of those directions at least once.
    """
    (r, c), (gr, gc) = world.cell_of(state), world.cell_of(goal)
    needed = [d for d, want in ((NORTH, gr < r), (SOUTH, gr > r), (EAST, gc > c), (WEST, gc < c)) if want]
    h, hg = world.heading_of(state), world.heading_of(goal)
    turns = min(
        sum(_turns(a, b) for a, b in itertools.pairwise((h, *order, hg))) for order in itertools.permutations(needed)
    )
    return abs(gr - r) + abs(gc - c) + turns


def astar(world: GridWorld, start: int, goal: int) -> list[int]:
    """A fewest-actions state path from ``start`` to ``goal`` (A* with :func:`heuristic`).

    Raises:
        NoPathError: If the goal cannot be reached.
    """
    counter = itertools.count()
    frontier: list[tuple[int, int, int]] = [(heuristic(world, start, goal), next(counter), start)]
    cost = {start: 0}
    parent: dict[int, int] = {}
    while frontier:
        _, _, s = heapq.heappop(frontier)
        if s == goal:
            path = [s]
            while path[-1] != start:
                path.append(parent[path[-1]])
            return path[::-1]
        for a in (FORWARD, LEFT, RIGHT):
            nxt = world.step(s, a)
            if nxt is None or cost[s] + 1 >= cost.get(nxt, 1 << 60):
                continue
            cost[nxt] = cost[s] + 1
            parent[nxt] = s
            heapq.heappush(frontier, (cost[nxt] + heuristic(world, nxt, goal), next(counter), nxt))
    raise NoPathError(start, goal, where=f"grid {world.name!r}" if world.name else "the grid")


class SubWorld(GridWorld):
    """The cells of a parent grid world inside 1-based inclusive row and column ranges (SF-ODNav's regions).

    Its states map to the parent's (:attr:`parent_state`), so a sub-world shares the parent's rendered
    images; its own row indices start at 0 with the first row kept.

    Args:
        parent: The whole world.
        rows: ``(first, last)`` rows, 1-based and inclusive (``None``: all).
        cols: ``(first, last)`` columns, 1-based and inclusive (``None``: all).
        name: A name for messages.

    Raises:
        ConfigError: If a range is reversed, leaves the parent, or holds no cell.

    Examples:
        >>> x1 = SubWorld(GridWorld([3, 3, 2]), rows=(2, 3), cols=(2, 3))
        >>> x1.rows, x1.offsets, x1.parent.cell_of(int(x1.parent_state[0]))
        ([2, 1], [1, 1], (1, 1))
    """

    def __init__(
        self,
        parent: GridWorld,
        rows: tuple[int, int] | None = None,
        cols: tuple[int, int] | None = None,
        name: str = "",
    ) -> None:
        height = len(parent.rows)
        width = max(o + n for n, o in zip(parent.rows, parent.offsets, strict=True))
        r0, r1 = _range("rows", rows, height)
        c0, c1 = _range("cols", cols, width)
        kept_rows: list[int] = []
        kept_offsets: list[int] = []
        first_row: int | None = None
        for r in range(r0 - 1, r1):
            lo, hi = max(parent.offsets[r], c0 - 1), min(parent.offsets[r] + parent.rows[r], c1)
            if hi <= lo:
                if kept_rows:
                    raise ConfigError(
                        "rows",
                        (r0, r1),
                        fix=f"row {r + 1} holds no cell of columns {c0}-{c1}: a region is one band of consecutive rows",
                    )
                continue
            first_row = r if first_row is None else first_row
            kept_rows.append(hi - lo)
            kept_offsets.append(lo)
        if first_row is None:
            raise ConfigError(
                "region", {"rows": (r0, r1), "cols": (c0, c1)}, fix=f"it holds no cell of {parent.name!r}"
            )
        super().__init__(kept_rows, kept_offsets, parent.cell_size, name=name or parent.name)
        self.parent, self.first_row = parent, first_row
        self.parent_state: NDArray[np.int64] = np.array(
            [parent.state((int(r) + first_row, int(c)), h) for r, c in self.cells for h in range(4)], dtype=np.int64
        )


def _range(field: str, span: tuple[int, int] | None, size: int) -> tuple[int, int]:
    if span is None:
        return 1, size
    lo, hi = int(span[0]), int(span[1])
    if not 1 <= lo <= hi <= size:
        raise ConfigError(field, span, fix=f"a 1-based inclusive range within 1..{size}")
    return lo, hi
