"""`Terrain`: the map every planner sees, and the checks that reject bad maps."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .moves import max_finite_cost

Cell = tuple[int, int]


class TerrainError(ValueError):
    """A map, image or cell that breaks the grid model."""


class TerrainFileError(TerrainError):
    """A file that cannot become a Terrain; the message names the file and the problem."""

    def __init__(self, path: str | Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = str(path)
        self.problem = problem

    def __reduce__(self) -> tuple:
        # Rebuilt from its two arguments, so that it crosses from a worker process to the parent intact.
        return type(self), (self.path, self.problem)


def file_sha256(path: str | Path) -> str:
    """The sha256 of a file's bytes: what pins an input file (a map, a scenario, a site) to the results made from it."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as error:
        raise TerrainFileError(path, f"cannot be read ({error.strerror})") from None


def _validated_cost(cost: Any) -> np.ndarray:
    array = np.asarray(cost)
    if array.ndim != 2:
        raise TerrainError(f"Terrain.cost must be a 2-D array (h, w); got shape {array.shape}")
    if array.size == 0:
        raise TerrainError(f"Terrain.cost is empty (shape {array.shape})")
    if array.dtype == bool or not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise TerrainError(
            f"Terrain.cost must hold numbers (int or float), got dtype {array.dtype}; "
            "for an occupancy grid use Terrain.from_obstacles"
        )
    array = array.astype(np.float64)
    for problem, bad in (("NaN", np.isnan(array)), ("-inf", np.isneginf(array))):
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise TerrainError(f"Terrain.cost contains {problem} at cell {(int(r), int(c))}")
    low = np.isfinite(array) & (array < 1.0)
    if low.any():
        r, c = np.argwhere(low)[0]
        raise TerrainError(f"finite cell costs must be >= 1; found {array[r, c]:g} at cell {(int(r), int(c))}")
    limit = max_finite_cost(array.shape)
    too_large = np.isfinite(array) & (array > limit)  # numpy, not a compiled pass: a first Terrain loads no JIT cache
    if too_large.any():
        r, c = np.argwhere(too_large)[0]
        raise TerrainError(
            f"finite cell costs must be <= {limit:.4g} on a {array.shape[0]}x{array.shape[1]} map, or exact integer "
            f"search would overflow; found {array[r, c]:g} at cell {(int(r), int(c))} (rescale the costs)"
        )
    return array


def _validated_image(image: Any, grid_shape: tuple[int, int], cell_px: int) -> np.ndarray:
    array = np.asarray(image)
    if array.ndim == 2:
        array = array[None]
    if array.ndim != 3:
        raise TerrainError(f"Terrain.image must be (C, H, W) or (H, W); got shape {array.shape}")
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
        raise TerrainError(f"Terrain.image must hold numbers, got dtype {array.dtype}")
    expected = (grid_shape[0] * cell_px, grid_shape[1] * cell_px)
    if array.shape[1:] != expected:
        raise TerrainError(
            f"Terrain.image is {array.shape[1]}x{array.shape[2]} pixels but a "
            f"{grid_shape[0]}x{grid_shape[1]} grid with cell_px={cell_px} needs "
            f"{expected[0]}x{expected[1]}"
        )
    array = array.astype(np.float32)
    if not np.isfinite(array).all():
        raise TerrainError("Terrain.image contains NaN or infinite pixels")
    return array


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.flags.writeable = False
    return array


def _unpickled(cls: type[Terrain], values: dict) -> Terrain:
    """A Terrain rebuilt from the attributes of a valid one: not validated again, but with its arrays frozen again."""
    world = object.__new__(cls)
    for name, value in values.items():
        object.__setattr__(world, name, _frozen(value) if isinstance(value, np.ndarray) else value)
    return world


@dataclass(frozen=True, eq=False)
class Terrain:
    """A planning grid and the orbital image it was made from.

    ``cost[r, c]`` is the traversal cost of a cell (``inf`` = obstacle, finite
    costs >= 1). ``image`` is what an orbiter sees, (C, H, W) float32 with
    ``H = h * cell_px``; when omitted it is the obstacle map (1 = obstacle).
    ``spec`` is a JSON-able record of how the map was made. Arrays are
    read-only: a planner cannot change the map it was given.
    """

    cost: np.ndarray
    image: np.ndarray | None = None
    cell_px: int = 1
    meters_per_cell: float | None = None
    spec: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        cost = _validated_cost(self.cost)
        if not isinstance(self.cell_px, (int, np.integer)) or isinstance(self.cell_px, bool) or self.cell_px < 1:
            raise TerrainError(f"Terrain.cell_px must be a positive integer; got {self.cell_px!r}")
        if self.meters_per_cell is not None and not (float(self.meters_per_cell) > 0 and np.isfinite(self.meters_per_cell)):
            raise TerrainError(f"Terrain.meters_per_cell must be positive; got {self.meters_per_cell!r}")
        if self.image is None:
            image = np.kron(~np.isfinite(cost), np.ones((self.cell_px, self.cell_px)))[None]
        else:
            image = self.image
        image = _validated_image(image, cost.shape, int(self.cell_px))
        try:
            spec = json.loads(json.dumps(dict(self.spec)))
        except (TypeError, ValueError) as error:
            raise TerrainError(f"Terrain.spec must be JSON-serialisable: {error}") from None
        object.__setattr__(self, "cost", _frozen(cost))
        object.__setattr__(self, "image", _frozen(image))
        object.__setattr__(self, "cell_px", int(self.cell_px))
        object.__setattr__(self, "spec", spec)

    def __reduce__(self) -> tuple:
        """Pickles and copies come back read-only too (unpickled arrays would be writeable, and no check runs)."""
        return _unpickled, (type(self), dict(vars(self)))

    @classmethod
    def from_obstacles(cls, obstacles: Any, **kwargs: Any) -> Terrain:
        """A uniform-cost grid (cost 1) from a boolean obstacle map."""
        blocked = np.asarray(obstacles)
        if blocked.dtype != bool:
            raise TerrainError(f"an obstacle map must be boolean; got dtype {blocked.dtype}")
        return cls(np.where(blocked, np.inf, 1.0), **kwargs)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid size (h, w) in planning cells."""
        return self.cost.shape  # type: ignore[return-value]

    @property
    def free(self) -> np.ndarray:
        """Boolean (h, w): True where a rover may stand."""
        return np.isfinite(self.cost)

    def contains(self, cell: Cell) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]

    def is_free(self, cell: Cell) -> bool:
        return self.contains(cell) and bool(np.isfinite(self.cost[cell]))

    def __repr__(self) -> str:
        name = self.spec.get("generator", "custom")
        return f"Terrain({self.shape[0]}x{self.shape[1]}, {name}, cell_px={self.cell_px})"


def as_cell(value: Any, what: str = "cell") -> Cell:
    """Normalise a (row, col) pair of integers, or fail naming the problem."""
    array = np.asarray(value)
    if array.shape != (2,) or not np.issubdtype(array.dtype, np.integer):
        raise TerrainError(f"{what} must be a (row, col) pair of integers; got {value!r}")
    return int(array[0]), int(array[1])


def as_cells(value: Any, what: str = "starts") -> np.ndarray:
    """One (row, col) pair or K of them, as a (K, 2) int64 array."""
    array = np.asarray(value)
    if array.ndim == 1:
        return np.array([as_cell(array, what)], dtype=np.int64)
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] == 0 or not np.issubdtype(array.dtype, np.integer):
        raise TerrainError(f"{what} must be one (row, col) pair or a (K, 2) integer array; got {array.dtype} of shape {array.shape}")
    return np.ascontiguousarray(array, dtype=np.int64)
