"""Occupancy-grid generators: the paper's rectangle maps, VIN-style gridworlds and DFS mazes.

Every map is uniform-cost (free cells cost 1) and any size, square or not;
the image is the obstacle map itself (``cell_px = 1``).  Reachability is not
forced here: the dataset builder samples goals and starts inside a connected
region, so a generator stays a plain description of the map family.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .generators import grid_shape, register_generator
from .grid import Terrain, TerrainError
from .params import flag, in_range, number_pair, positive_integer


def _with_border(blocked: np.ndarray) -> np.ndarray:
    blocked[0, :] = blocked[-1, :] = True
    blocked[:, 0] = blocked[:, -1] = True
    return blocked


def _random_rectangles(rng: np.random.Generator, n: int, shape: tuple[int, int], sides: tuple[int, int]) -> np.ndarray:
    """(n, 4) rows of (row, col, height, width): sides uniform in ``sides``, placed uniformly inside ``shape``."""
    heights = np.minimum(rng.integers(sides[0], sides[1] + 1, size=n), shape[0])
    widths = np.minimum(rng.integers(sides[0], sides[1] + 1, size=n), shape[1])
    rows = rng.integers(0, shape[0] - heights + 1)
    cols = rng.integers(0, shape[1] - widths + 1)
    return np.column_stack([rows, cols, heights, widths])


@register_generator("grid-rects-v1", "paper-style grid maps: random rectangles up to a drawn coverage, border wall")
def grid_rects(
    rng: np.random.Generator,
    size: int | tuple[int, int] = 64,
    coverage: tuple[float, float] = (0.1, 0.3),
    max_side_fraction: float = 0.2,
    border: bool = True,
) -> Terrain:
    """Axis-aligned rectangles are dropped until they cover a fraction of the
    map drawn uniformly from ``coverage``.  Sides are uniform in
    ``1 .. max_side_fraction * min(h, w)`` so the family scales with the map."""
    shape = grid_shape(size)
    low, high = number_pair(coverage, "coverage", 0.0, 0.9)
    max_side_fraction = in_range(max_side_fraction, "max_side_fraction", 0.0, 1.0, open_low=True)
    border = flag(border, "border")
    if border and min(shape) < 3:
        raise TerrainError(f"a map with a border wall needs at least 3x3 cells; got {shape[0]}x{shape[1]}")
    blocked = _with_border(np.zeros(shape, dtype=bool)) if border else np.zeros(shape, dtype=bool)
    inner = blocked[1:-1, 1:-1] if border else blocked
    target = rng.uniform(low, high) * inner.size
    sides = (1, max(1, round(max_side_fraction * min(inner.shape))))
    covered = 0
    while covered < target:  # rectangles are drawn in batches, used in order until the target is met
        for r, c, hh, ww in _random_rectangles(rng, 32, inner.shape, sides).tolist():
            patch = inner[r : r + hh, c : c + ww]
            covered += patch.size - int(np.count_nonzero(patch))
            patch[...] = True
            if covered >= target:
                break
    return Terrain.from_obstacles(blocked, spec={"obstacle_fraction": float(blocked.mean())})


@register_generator("grid-vin-v1", "VIN-style gridworlds: a random number of small rectangular obstacles, border wall")
def grid_vin(
    rng: np.random.Generator,
    size: int | tuple[int, int] = 16,
    obstacle_rate: float = 0.1,
    max_obstacle_size: int = 2,
) -> Terrain:
    """A border wall plus ``n`` obstacles, ``n`` uniform in ``0 .. obstacle_rate
    * interior cells``, each a rectangle with sides in ``1 .. max_obstacle_size``."""
    shape = grid_shape(size)
    if min(shape) < 3:
        raise TerrainError(f"a gridworld with a border wall needs at least 3x3 cells; got {shape[0]}x{shape[1]}")
    obstacle_rate = in_range(obstacle_rate, "obstacle_rate", 0.0, 1.0)
    max_obstacle_size = positive_integer(max_obstacle_size, "max_obstacle_size")
    blocked = _with_border(np.zeros(shape, dtype=bool))
    inner = blocked[1:-1, 1:-1]
    count = int(rng.integers(0, round(obstacle_rate * inner.size) + 1))
    for r, c, hh, ww in _random_rectangles(rng, count, inner.shape, (1, int(max_obstacle_size))).tolist():
        inner[r : r + hh, c : c + ww] = True
    return Terrain.from_obstacles(blocked, spec={"obstacles": count, "obstacle_fraction": float(blocked.mean())})


@njit(cache=True)
def _carve_dfs_maze(rows: int, cols: int, start: int, choices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Randomised depth-first search over a rows x cols lattice of maze cells.

    Returns (open_east, open_south): whether the wall east of / south of each
    lattice cell was carved.  ``choices`` holds one uniform number per carve,
    so the maze is a pure function of the caller's generator.
    """
    open_east = np.zeros((rows, cols), dtype=np.bool_)
    open_south = np.zeros((rows, cols), dtype=np.bool_)
    visited = np.zeros(rows * cols, dtype=np.bool_)
    stack = np.empty(rows * cols, dtype=np.int64)
    options = np.empty(4, dtype=np.int64)
    stack[0] = start
    visited[start] = True
    top = 1
    used = 0
    while top > 0:
        cell = stack[top - 1]
        r = cell // cols
        c = cell - r * cols
        n = 0
        if c + 1 < cols and not visited[cell + 1]:
            options[n] = cell + 1
            n += 1
        if r + 1 < rows and not visited[cell + cols]:
            options[n] = cell + cols
            n += 1
        if c > 0 and not visited[cell - 1]:
            options[n] = cell - 1
            n += 1
        if r > 0 and not visited[cell - cols]:
            options[n] = cell - cols
            n += 1
        if n == 0:
            top -= 1
            continue
        nxt = options[min(n - 1, int(choices[used] * n))]
        used += 1
        nr = nxt // cols
        nc = nxt - nr * cols
        if nr == r:
            open_east[r, min(c, nc)] = True
        else:
            open_south[min(r, nr), c] = True
        visited[nxt] = True
        stack[top] = nxt
        top += 1
    return open_east, open_south


@register_generator("grid-maze-v1", "depth-first-search mazes with a decimation fraction of walls removed (GPPN-style)")
def grid_maze(
    rng: np.random.Generator,
    size: int | tuple[int, int] = 15,
    decimation: float = 0.0,
) -> Terrain:
    """Maze cells sit at odd (row, col); a randomised DFS carves a spanning
    tree between them, then a ``decimation`` fraction of the remaining inner
    walls is removed, which opens loops and alternative routes.  Even sides
    leave a double wall on the south/east edge."""
    shape = grid_shape(size)
    if min(shape) < 3:
        raise TerrainError(f"a maze needs at least 3x3 cells; got {shape[0]}x{shape[1]}")
    decimation = in_range(decimation, "decimation", 0.0, 1.0)
    rows, cols = (shape[0] - 1) // 2, (shape[1] - 1) // 2
    start = int(rng.integers(rows * cols))
    open_east, open_south = _carve_dfs_maze(rows, cols, start, rng.random(rows * cols))
    blocked = np.ones(shape, dtype=bool)
    blocked[1 : 2 * rows : 2, 1 : 2 * cols : 2] = False
    blocked[1 : 2 * rows : 2, 2 : 2 * cols : 2] = ~open_east[:, :-1]
    blocked[2 : 2 * rows : 2, 1 : 2 * cols : 2] = ~open_south[:-1, :]
    walls = np.concatenate(
        [
            np.argwhere(~open_east[:, :-1]) * 2 + (1, 2),
            np.argwhere(~open_south[:-1, :]) * 2 + (2, 1),
        ]
    )
    removed = walls[rng.choice(len(walls), size=round(decimation * len(walls)), replace=False)]
    blocked[removed[:, 0], removed[:, 1]] = False
    return Terrain.from_obstacles(blocked, spec={"walls_removed": len(removed), "obstacle_fraction": float(blocked.mean())})
