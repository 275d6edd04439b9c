"""Top-down pictures of scenes: rooms, nodes coloured by room or zone, objects, a trajectory, start and goal.

Matplotlib is used through its object API (``Figure``), so no display or pyplot state is touched.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from .scene import Scene


def _palette(n: int) -> NDArray[np.float64]:
    from matplotlib import colormaps

    cmap = colormaps["tab20"]
    return np.array([cmap(i % 20) for i in range(max(n, 1))])


def plot_scene(
    scene: Scene,
    trajectory: Sequence[int] | None = None,
    goals: Sequence[int] | None = None,
    zones: Sequence[int] | NDArray[np.int64] | None = None,
    ax: Any = None,
    title: str | None = None,
    show_objects: bool = True,
    highlight: str | None = None,
) -> Figure:
    """Draw ``scene`` from above.

    Args:
        scene: The scene.
        trajectory: Node indices visited, in order (drawn as arrows; its first node is the start).
        goals: Goal node indices (ringed in red).
        zones: One zone label per node (-1: none); colours nodes by zone instead of by room.
        ax: A matplotlib axes to draw into (a new figure when omitted).
        title: Axes title.
        show_objects: Mark objects (small crosses).
        highlight: An obj_id to label by name.

    Returns:
        The figure.
    """
    if ax is None:
        fig = Figure(figsize=(7, 6), dpi=100)
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    g = scene.graph
    xy = g.pos[:, :2]
    kinds = sorted({r.kind for r in scene.rooms} | set(scene.node_rooms or ()))
    colours = _palette(len(kinds))
    for room in scene.rooms:
        x0, y0, x1, y1 = room.box
        c = colours[kinds.index(room.kind)]
        ax.add_patch(_rect(x0, y0, x1 - x0, y1 - y0, c))
        ax.text((x0 + x1) / 2, y1 - 0.3, room.kind, ha="center", va="top", fontsize=7, color="0.25")
    src, dst = g.edge_array()[0].T
    ax.plot(np.stack([xy[src, 0], xy[dst, 0]]), np.stack([xy[src, 1], xy[dst, 1]]), color="0.75", lw=0.6, zorder=1)
    if zones is not None:
        z = np.asarray(zones)
        zc = _palette(int(z.max()) + 1 if z.size else 1)
        node_colours = np.where((z >= 0)[:, None], zc[np.maximum(z, 0)], np.array([0.85, 0.85, 0.85, 1.0]))
    elif scene.node_rooms:
        node_colours = colours[[kinds.index(r) for r in scene.node_rooms]]
    else:
        node_colours = np.tile([0.3, 0.45, 0.7, 1.0], (g.num_nodes, 1))
    ax.scatter(xy[:, 0], xy[:, 1], s=14, c=node_colours, edgecolors="0.3", linewidths=0.3, zorder=2)
    if show_objects:
        placed = [o for o in scene.objects if o.position is not None or o.node >= 0]
        oxy = np.array([o.position[:2] if o.position is not None else xy[o.node] for o in placed]).reshape(-1, 2)
        if len(oxy):
            ax.scatter(oxy[:, 0], oxy[:, 1], marker="x", s=10, color="0.35", lw=0.6, zorder=2)
        for o, p in zip(placed, oxy, strict=True):
            if o.obj_id == highlight:
                ax.scatter([p[0]], [p[1]], marker="*", s=120, color="gold", edgecolors="k", zorder=5)
                ax.annotate(o.name, p, textcoords="offset points", xytext=(4, 4), fontsize=8)
    if goals is not None and len(goals):
        gi = np.asarray(goals)
        ax.scatter(
            xy[gi, 0], xy[gi, 1], s=70, facecolors="none", edgecolors="red", linewidths=1.2, zorder=3, label="goal"
        )
    if trajectory is not None and len(trajectory):
        t = np.asarray(trajectory)
        for a, b in zip(t[:-1], t[1:], strict=True):
            ax.annotate(
                "", xy=xy[b], xytext=xy[a], arrowprops={"arrowstyle": "->", "color": "black", "lw": 1.1}, zorder=4
            )
        ax.scatter(
            [xy[t[0], 0]], [xy[t[0], 1]], marker="s", s=60, color="limegreen", edgecolors="k", zorder=5, label="start"
        )
        ax.scatter([xy[t[-1], 0]], [xy[t[-1], 1]], marker="o", s=40, color="black", zorder=5, label="end")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or scene.scan, fontsize=9)
    if goals is not None or trajectory is not None:
        ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
    return fig


def plot_zones(
    scene: Scene,
    trajectory: Sequence[int],
    partitions: Sequence[dict[int, int]],
    at: Sequence[int],
    panels: int = 4,
    title: str | None = None,
) -> Figure:
    """Zone partitions over time, as AZHP's Fig. 4 / 5.

    One panel per partition: nodes of G_t coloured by zone, unexplored nodes grey, the trajectory up to
    that moment.

    Args:
        scene: The scene.
        trajectory: The whole trajectory (node indices).
        partitions: ``{node: zone}`` per partition, in order.
        at: Trajectory length when each partition was made.
        panels: At most this many panels (evenly chosen, the last always included).
        title: Figure title.
    """
    chosen = sorted({round(x) for x in np.linspace(0, len(partitions) - 1, min(panels, len(partitions)))})
    fig = Figure(figsize=(4.2 * max(1, len(chosen)), 4.2), dpi=100)
    axes = fig.subplots(1, max(1, len(chosen)), squeeze=False)[0]
    for ax, k in zip(axes, chosen, strict=False):
        zones = np.full(scene.graph.num_nodes, -1, dtype=np.int64)
        for node, zone in partitions[k].items():
            zones[node] = zone
        plot_scene(
            scene,
            list(trajectory[: max(1, at[k])]),
            zones=zones,
            ax=ax,
            show_objects=False,
            title=f"partition {k + 1}: {int(zones.max()) + 1} zones, step {at[k]}",
        )
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def plot_grid_values(
    cells: NDArray[np.int64],
    values: NDArray[np.float64],
    path: Sequence[tuple[int, int]] = (),
    goal: tuple[int, int] | None = None,
    title: str | None = None,
    label: str = "successor-feature similarity",
) -> Figure:
    """A value per grid cell as a heatmap, with a path of cells drawn on it (SF-ODNav's Fig. 1).

    Args:
        cells: ``(C, 2)`` (row, column) of each cell.
        values: ``(C,)`` one value per cell.
        path: Cells of a path, start first (drawn as a line with its start marked).
        goal: The goal cell (a star).
        title: Figure title.
        label: Colour-bar label.
    """
    rows, cols = int(cells[:, 0].max()) + 1, int(cells[:, 1].max()) + 1
    grid = np.full((rows, cols), np.nan)
    grid[cells[:, 0], cells[:, 1]] = values
    fig = Figure(figsize=(max(4.0, cols * 0.28), max(4.0, rows * 0.28)), dpi=100)
    ax = fig.subplots()
    image = ax.imshow(grid, cmap="viridis", interpolation="nearest")
    fig.colorbar(image, ax=ax, shrink=0.6, label=label)
    if len(path):
        r, c = np.array(path).T
        ax.plot(c, r, color="white", lw=2, zorder=3)
        ax.scatter([c[0]], [r[0]], color="white", edgecolor="black", s=60, zorder=4, label="start")
    if goal is not None:
        ax.scatter([goal[1]], [goal[0]], marker="*", color="red", edgecolor="black", s=160, zorder=5, label="goal")
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    if len(path) or goal is not None:
        ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def _rect(x: float, y: float, w: float, h: float, colour: NDArray[np.float64]) -> Any:
    from matplotlib.patches import Rectangle

    face = (*colour[:3], 0.18)
    return Rectangle((x, y), w, h, facecolor=face, edgecolor="0.4", lw=0.8, zorder=0)


def save_png(fig: Figure, path: str | Path) -> Path:
    """Write a figure to PNG (parents created)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    return out


def scene_image(
    scene: Scene, trajectory: Sequence[int] | None = None, goals: Sequence[int] | None = None
) -> NDArray[np.uint8]:
    """The picture as an ``(H, W, 3)`` uint8 array (what ``render()`` returns)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = plot_scene(scene, trajectory, goals)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # type: ignore[no-untyped-call]
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()  # type: ignore[no-untyped-call]


def plot_semantic_map(
    labels: NDArray[np.int16],
    observed: NDArray[np.bool_],
    origin: tuple[float, float],
    resolution: float,
    poses: Sequence[tuple[float, float, float]],
    goal: NDArray[np.bool_] | None = None,
    names: Sequence[str] = (),
    title: str = "",
) -> Figure:
    """A top-down semantic map being built.

    Each observed cell in its top label's colour, the robot's path and final heading, the goal's cells outlined.
    """
    n = int(labels.max()) + 1 if labels.size and labels.max() >= 0 else 1
    colours = _palette(max(n, 2))[:, :3].copy()
    colours[0], colours[1] = (0.93, 0.91, 0.86), (0.35, 0.35, 0.35)  # floor, wall (objectnav's ids 0 and 1)
    image = np.ones((*labels.shape, 3))
    image[observed] = 0.85
    seen = observed & (labels >= 0)
    image[seen] = colours[labels[seen]]
    if goal is not None:
        image[goal & ~seen] = (1.0, 0.85, 0.85)
    fig = Figure(figsize=(7, 7 * labels.shape[0] / max(1, labels.shape[1])))
    ax = fig.subplots()
    extent = (origin[0], origin[0] + labels.shape[1] * resolution, origin[1], origin[1] + labels.shape[0] * resolution)
    ax.imshow(image, origin="lower", extent=extent, interpolation="nearest")
    if goal is not None and goal.any():
        ax.contour(goal.astype(float), levels=[0.5], colors="red", linewidths=1.0, origin="lower", extent=extent)
    if poses:
        xy = np.array([p[:2] for p in poses])
        ax.plot(xy[:, 0], xy[:, 1], "-", color="black", linewidth=1.2)
        x, y, theta = poses[-1]
        ax.annotate(
            "",
            xy=(x + 0.6 * np.cos(theta), y + 0.6 * np.sin(theta)),
            xytext=(x, y),
            arrowprops={"arrowstyle": "->", "color": "black"},
        )
    present = sorted({int(v) for v in np.unique(labels[seen])})[:12]
    for k in present:
        ax.plot([], [], "s", color=colours[k], label=names[k] if k < len(names) else str(k))
    if present:
        ax.legend(loc="upper right", fontsize=6, framealpha=0.8)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return fig
