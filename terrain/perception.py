"""A classical perception baseline: a cost grid estimated from the orbital image alone.

Learned planners see only the image channels and the goal; this module gives
classical planners the same information, so the two can be compared on what
they perceive rather than on who was handed the ground truth.

The pipeline, per image:

1. Take the gray channel, blur it lightly (``blur_px``) and compute the
   Sobel gradient magnitude.  Slopes steep enough to matter show up as sharp
   shading changes: crater walls, their cast shadows, rims and rocks.
2. Express it in robust image units, dividing by the median absolute
   deviation of the gray level (so sun elevation and exposure cancel out).
3. Per planning cell, average it and add ``edge_weight`` times the fraction of
   edge pixels (channel 1 when present, else Canny of the gray image).
4. Divide by ``gain`` to read the score as an estimated tangent of the slope,
   and apply the slope rule: above ``tan(max_slope_deg)`` the cell is an
   obstacle, below it the cost is ``1 + slope_cost * (estimate / limit)^2``.

``gain`` was calibrated on ``mars-synth-v1`` scenes (seeds disjoint from any
test), where it holds for both slope limits of the presets; on real images it
is a starting point, to be re-fitted with :func:`obstacle_recovery`.
A binary image (values 0 and 1 only) is read as an occupancy map instead:
a cell is an obstacle when any of its pixels is 1.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from . import slope as slope_rule
from .grid import Terrain, TerrainError
from .imagery import canny_edges
from .params import in_range, positive_integer, positive_number

#: Robust gradient units per unit tangent of slope, fitted on mars-synth-v1.
DEFAULT_GAIN = 1.8


def _cell_mean(values: np.ndarray, cell_px: int) -> np.ndarray:
    h, w = values.shape[0] // cell_px, values.shape[1] // cell_px
    return values.reshape(h, cell_px, w, cell_px).mean(axis=(1, 3))


def slope_score(image: np.ndarray, cell_px: int, blur_px: float = 0.5, edge_weight: float = 2.0) -> np.ndarray:
    """Per-cell shading-change score (robust gradient units) of a (C, H, W) image."""
    gray = image[0].astype(np.float64)
    median = float(np.median(gray))
    spread = 1.4826 * float(np.median(np.abs(gray - median))) + 1e-3
    smooth = cv2.GaussianBlur(gray, (0, 0), sigmaX=blur_px) if blur_px > 0 else gray
    gradient = np.hypot(cv2.Sobel(smooth, cv2.CV_64F, 1, 0, ksize=3), cv2.Sobel(smooth, cv2.CV_64F, 0, 1, ksize=3)) / (
        8.0 * spread
    )
    edges = image[1] if image.shape[0] > 1 else canny_edges(np.clip(gray, 0.0, 1.0))
    return _cell_mean(gradient, cell_px) + edge_weight * _cell_mean(edges.astype(np.float64), cell_px)


def perceive(
    image: Terrain | np.ndarray,
    *,
    cell_px: int | None = None,
    max_slope_deg: float = slope_rule.DEFAULT_MAX_SLOPE_DEG,
    slope_cost: float = slope_rule.DEFAULT_SLOPE_COST,
    gain: float = DEFAULT_GAIN,
    blur_px: float = 0.5,
    edge_weight: float = 2.0,
) -> Terrain:
    """Estimate a Terrain's cost grid from its image only (see the module doc for the pipeline).

    ``image`` is a Terrain (its image and ``cell_px`` are used, its costs
    ignored) or a (C, H, W) / (H, W) array with ``cell_px`` given.
    The result keeps the image and records the pipeline in ``spec``.
    """
    meters_per_cell, source = None, {}
    if isinstance(image, Terrain):
        meters_per_cell, source = image.meters_per_cell, image.spec
        cell_px = image.cell_px if cell_px is None else cell_px
        pixels = image.image
    else:
        pixels = np.asarray(image, dtype=np.float32)
        pixels = pixels[None] if pixels.ndim == 2 else pixels
        if cell_px is None:
            raise TerrainError("perceive() of a bare image needs cell_px (pixels per planning cell)")
    cell_px = positive_integer(cell_px, "cell_px")
    if pixels.ndim != 3 or pixels.shape[1] % cell_px or pixels.shape[2] % cell_px:
        raise TerrainError(f"an image of shape {pixels.shape} does not split into {cell_px}x{cell_px}-pixel cells")
    max_slope_deg = in_range(max_slope_deg, "max_slope_deg", 0.0, 90.0, open_low=True, open_high=True)
    gain = positive_number(gain, "gain")
    params = {
        "max_slope_deg": max_slope_deg,
        "slope_cost": slope_cost,
        "gain": gain,
        "blur_px": blur_px,
        "edge_weight": edge_weight,
    }
    if np.isin(pixels[0], (0.0, 1.0)).all():
        blocked = _cell_mean(pixels[0].astype(np.float64), cell_px) > 0
        cost = np.where(blocked, np.inf, 1.0)
        method = "occupancy"
    else:
        limit = math.tan(math.radians(max_slope_deg))
        estimate = slope_score(pixels, cell_px, blur_px, edge_weight) / gain
        cost = np.where(estimate > limit, np.inf, 1.0 + slope_cost * (np.minimum(estimate, limit) / limit) ** 2)
        method = "shading-gradient"
    spec = {"perceived": {"method": method, **params}, "source": source}
    return Terrain(cost, pixels, cell_px=int(cell_px), meters_per_cell=meters_per_cell, spec=spec)


def with_free_goal(cost: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """An estimated cost grid with the goal cell free: its estimated cost, or 1 where the estimate blocked it.

    A rover is sent to a goal known to be reachable; a planner handed a map
    that blocks it could only refuse, which says nothing of the planner.
    """
    cost = cost.copy()
    if not np.isfinite(cost[goal]):
        cost[goal] = 1.0
    return cost


def obstacle_recovery(truth: Terrain | np.ndarray, estimate: Terrain | np.ndarray) -> dict[str, float]:
    """Per-cell precision, recall, F1 and IoU of the estimated obstacles against the true ones.

    Precision is 1.0 when nothing was flagged, recall 1.0 when there was
    nothing to find (no cell can be wrong in those cases).
    """
    true_cost = truth.cost if isinstance(truth, Terrain) else np.asarray(truth)
    est_cost = estimate.cost if isinstance(estimate, Terrain) else np.asarray(estimate)
    if true_cost.shape != est_cost.shape:
        raise TerrainError(f"cannot compare a {true_cost.shape} grid with a {est_cost.shape} grid")
    actual, flagged = ~np.isfinite(true_cost), ~np.isfinite(est_cost)
    hits = int(np.count_nonzero(actual & flagged))
    precision = hits / int(np.count_nonzero(flagged)) if flagged.any() else 1.0
    recall = hits / int(np.count_nonzero(actual)) if actual.any() else 1.0
    union = int(np.count_nonzero(actual | flagged))
    return {
        "precision": precision,
        "recall": recall,
        "f1": 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0,
        "iou": hits / union if union else 1.0,
        "true_obstacles": int(np.count_nonzero(actual)),
        "flagged": int(np.count_nonzero(flagged)),
    }
