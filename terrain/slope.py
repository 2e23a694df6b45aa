"""The slope rule: from a digital elevation model to a planning-cell cost grid.

Shared by the synthetic Mars generator and the real-DEM loaders, so that a
cell means the same thing whether its elevations were made or measured.
A cell is an obstacle when the steepest pixel inside it exceeds
``max_slope_deg`` (or when any pixel has no elevation); below the limit its
cost rises with the square of that slope, from 1 on flat ground to
``1 + slope_cost`` at the limit.
"""

from __future__ import annotations

import numpy as np

from .grid import TerrainError
from .params import in_range, positive_number

#: The default rover's slope limit (degrees) and the extra cost of a cell at that limit, for every map made or read here.
DEFAULT_MAX_SLOPE_DEG = 25.0
DEFAULT_SLOPE_COST = 4.0


def slope_degrees(dem: np.ndarray, meters_per_pixel: float) -> np.ndarray:
    """Per-pixel slope in degrees, from central differences (one-sided at the edges).

    NaN elevations (no data) give NaN slopes at that pixel and its neighbours.
    """
    dem = np.asarray(dem, dtype=np.float64)
    if dem.ndim != 2 or min(dem.shape) < 2:
        raise TerrainError(f"a DEM must be a 2-D array of at least 2x2 pixels; got shape {dem.shape}")
    if not (meters_per_pixel > 0 and np.isfinite(meters_per_pixel)):
        raise TerrainError(f"meters_per_pixel must be a positive number; got {meters_per_pixel!r}")
    d_row, d_col = np.gradient(dem, float(meters_per_pixel))
    return np.degrees(np.arctan(np.hypot(d_row, d_col)))


def cell_max(values: np.ndarray, cell_px: int) -> np.ndarray:
    """Maximum over each ``cell_px`` x ``cell_px`` block; NaN counts as +inf."""
    h, w = values.shape[0] // cell_px, values.shape[1] // cell_px
    blocks = np.where(np.isnan(values), np.inf, values)[: h * cell_px, : w * cell_px]
    return blocks.reshape(h, cell_px, w, cell_px).max(axis=(1, 3))


def slope_cost(
    dem: np.ndarray,
    meters_per_pixel: float,
    cell_px: int,
    max_slope_deg: float,
    slope_cost: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(cost grid, steepest slope per cell in degrees) under the slope rule.

    The DEM's height and width must be multiples of ``cell_px``.
    """
    max_slope_deg = in_range(max_slope_deg, "max_slope_deg", 0.0, 90.0, open_low=True, open_high=True)
    slope_cost = positive_number(slope_cost, "slope_cost", allow_zero=True)
    if dem.shape[0] % cell_px or dem.shape[1] % cell_px:
        raise TerrainError(f"a {dem.shape[0]}x{dem.shape[1]} DEM does not split into {cell_px}x{cell_px}-pixel cells")
    steepest = cell_max(slope_degrees(dem, meters_per_pixel), cell_px)
    cost = np.where(
        steepest > max_slope_deg, np.inf, 1.0 + slope_cost * (np.minimum(steepest, max_slope_deg) / max_slope_deg) ** 2
    )
    return cost, steepest
