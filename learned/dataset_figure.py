"""The dataset figure of the paper: a grid map; a Martian gray image, its edge image and target image."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from terrain import Terrain

from . import atomic
from .datasets import Dataset, goal_image


def dataset_figure(
    grid: Terrain,
    grid_goal: tuple[int, int],
    mars: Terrain,
    mars_goal: tuple[int, int],
    out: str | Path,
    dpi: int = 150,
) -> Path:
    """Write a PNG with four panels: (a) grid map with its goal, (b) gray image, (c) Canny edge image,
    (d) target image of the Mars map.  The Mars map's true obstacles are outlined in (b) for reference."""
    if mars.image.shape[0] < 2:
        raise ValueError("the Mars terrain needs (gray, edges) image channels")
    fig = Figure(figsize=(12.8, 3.6))
    axes = fig.subplots(1, 4)
    axes[0].imshow(~grid.free, cmap="gray_r", vmin=0, vmax=1, interpolation="nearest")
    axes[0].plot(grid_goal[1], grid_goal[0], "o", color="tab:blue", markersize=6)
    axes[0].set_title(f"(a) grid map {grid.shape[0]}x{grid.shape[1]}, goal")
    axes[1].imshow(mars.image[0], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    blocked = np.kron(~mars.free, np.ones((mars.cell_px, mars.cell_px)))
    axes[1].contour(blocked, levels=[0.5], colors="tab:red", linewidths=0.6)
    axes[1].set_title(
        f"(b) gray image {mars.image.shape[1]}x{mars.image.shape[2]}\n(red: slope obstacles, not an input)", fontsize=9
    )
    axes[2].imshow(mars.image[1], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    axes[2].set_title("(c) edge image (Canny)")
    axes[3].imshow(goal_image(mars.shape, mars_goal, mars.cell_px), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    axes[3].set_title("(d) target image")
    for axis in axes:
        axis.set_xticks([])
        axis.set_yticks([])
    fig.tight_layout()
    out = Path(out)
    with atomic.replacing(out) as scratch:
        fig.savefig(scratch, dpi=dpi)
    return out


def dataset_figure_from(grid_data: Dataset, mars_data: Dataset, out: str | Path, index: int = 0, goal: int = 0) -> Path:
    """The same figure drawn from map ``index`` (and its ``goal``-th goal) of two stored datasets."""
    grid, mars = grid_data[index], mars_data[index]
    return dataset_figure(
        grid.terrain, tuple(int(v) for v in grid.goal[goal]), mars.terrain, tuple(int(v) for v in mars.goal[goal]), out
    )
