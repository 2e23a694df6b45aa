"""Where rasters lie on the ground, and putting an image and a DEM on one grid (rasterio, the ``geo`` extra).

An orbital image and a DEM of one site rarely share a pixel grid: a HiRISE
orthoimage at 0.25-0.6 m and its DTM at 1 m, a mosaic of map tiles beside a
mission DEM, crops with different footprints.  :func:`coregister` reads where
each file lies (its CRS and affine transform), refuses pairs that cannot be
combined honestly (different CRSs, degrees, rotated grids, no overlap), and
resamples both onto one north-up grid of square pixels over their overlap,
aligned at the overlap's north-west corner so that ``cell_px`` x ``cell_px``
pixels make one planning cell:

* the image by area-weighted average (GDAL ``average``): each pixel is the
  mean of the image it covers, whether that shrinks or enlarges the image;
* the DEM by bilinear interpolation (GDAL ``bilinear``) between its pixel
  centres.  A pixel whose interpolation would use a no-data elevation, or
  lies beyond the DEM's outermost pixel centres, gets no height: missing
  elevations become obstacles, never invented heights.

Transforms are recorded as rasterio's affine coefficients ``(a, b, c, d, e,
f)``: ``x = a * col + b * row + c``, ``y = d * col + e * row + f``, for pixel
corners, in the CRS's units (metres).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from . import imagery
from .grid import TerrainFileError

GEO_EXTRA = "pip install 'roverbench[geo]'"
#: Two transforms closer than this fraction of a pixel are one grid: nothing is resampled.
SAME_GRID_TOLERANCE = 1e-6


def require_rasterio(path: str | Path, why: str) -> ModuleType:
    """The rasterio module, or a :class:`TerrainFileError` saying ``why`` it is needed and how to install it."""
    try:
        import rasterio
    except ImportError:
        raise TerrainFileError(path, f"{why} needs rasterio: {GEO_EXTRA}") from None
    return rasterio


def read_with_rasterio(path: str | Path, why: str) -> np.ndarray:
    """Every band of a raster GDAL can decode, as (H, W) or (H, W, bands), the layout tifffile gives."""
    pixels = _with_raster(path, why, lambda source: source.read())
    return pixels[0] if len(pixels) == 1 else np.moveaxis(pixels, 0, -1)


def _with_raster(path: str | Path, why: str, read: Callable[[Any], Any]) -> Any:
    """``read(source)`` on the file opened by rasterio; a file GDAL cannot open or decode is a TerrainFileError."""
    rasterio = require_rasterio(path, why)
    from rasterio.errors import NotGeoreferencedWarning, RasterioError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(path) as source:
                return read(source)
    except (RasterioError, UnicodeDecodeError) as error:  # GDAL decodes a damaged header's text as UTF-8
        raise TerrainFileError(path, f"not a readable raster ({error})") from None


@dataclass(frozen=True)
class Placement:
    """Where a raster's pixels lie: its CRS, its north-up affine transform and its size."""

    crs: Any  # rasterio.crs.CRS
    transform: Any  # affine.Affine
    shape: tuple[int, int]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(west, south, east, north) of the pixels' outer edges."""
        t = self.transform
        return t.c, t.f + t.e * self.shape[0], t.c + t.a * self.shape[1], t.f

    @property
    def centre_bounds(self) -> tuple[float, float, float, float]:
        """(west, south, east, north) of the outermost pixel centres: where interpolation is defined."""
        west, south, east, north = self.bounds
        half_x, half_y = self.transform.a / 2, -self.transform.e / 2
        return west + half_x, south + half_y, east - half_x, north - half_y

    def record(self) -> dict:
        return {"transform": list(self.transform)[:6], "shape": list(self.shape)}


def placement(path: str | Path) -> Placement:
    """The georeferencing of a raster file, refused unless it is a north-up grid in a metric CRS."""
    crs, transform, shape = _with_raster(
        path, "co-registering an image and a DEM through their georeferencing",
        lambda source: (source.crs, source.transform, (source.height, source.width)),
    )  # fmt: skip
    if crs is None:
        raise TerrainFileError(path, "carries no coordinate reference system, so it cannot be co-registered")
    if transform.b != 0 or transform.d != 0 or transform.a <= 0 or transform.e >= 0:
        raise TerrainFileError(
            path, f"is not a north-up grid (transform {tuple(transform)[:6]}); warp it north-up first (gdalwarp)"
        )
    if not crs.is_projected:
        raise TerrainFileError(path, "is in a geographic CRS (degrees); reproject it to a metric projection (gdalwarp -t_srs)")
    unit, factor = crs.units_factor
    if not math.isclose(factor, 1.0):
        raise TerrainFileError(path, f"its CRS is in {unit}, not metres; reproject it to a metric projection (gdalwarp -t_srs)")
    return Placement(crs, transform, shape)


@dataclass(frozen=True)
class CellGrid:
    """The grid an image and a DEM are resampled onto: square pixels, ``cell_px`` of them per cell side."""

    crs: Any
    west: float
    north: float
    meters_per_pixel: float
    cell_px: int
    rows: int  # cells
    cols: int

    @property
    def shape_px(self) -> tuple[int, int]:
        return self.rows * self.cell_px, self.cols * self.cell_px

    @property
    def pixel_transform(self) -> Any:
        from affine import Affine

        return Affine(self.meters_per_pixel, 0.0, self.west, 0.0, -self.meters_per_pixel, self.north)

    @property
    def cell_transform(self) -> Any:
        from affine import Affine

        return self.pixel_transform @ Affine.scale(self.cell_px)

    def record(self) -> dict:
        """JSON: the CRS (WKT), both transforms, the extent and the size."""
        height, width = self.shape_px
        return {
            "crs": self.crs.to_wkt(),
            "pixel_transform": list(self.pixel_transform)[:6],
            "cell_transform": list(self.cell_transform)[:6],
            "bounds": [
                self.west,
                self.north - height * self.meters_per_pixel,
                self.west + width * self.meters_per_pixel,
                self.north,
            ],
            "shape_px": [height, width],
            "shape_cells": [self.rows, self.cols],
        }


def _extent_text(bounds: tuple[float, float, float, float]) -> str:
    west, south, east, north = bounds
    return f"x {west:.1f}..{east:.1f}, y {south:.1f}..{north:.1f}"


def common_grid(
    image: Placement, dem: Placement, meters_per_pixel: float, cell_px: int, image_path: Path, dem_path: Path, max_pixels: int
) -> CellGrid:
    """The whole cells of ``meters_per_pixel * cell_px`` metres that fit in the overlap of the two footprints.

    A grid of more than ``max_pixels`` pixels is refused before anything is allocated.
    """
    if image.crs != dem.crs:
        raise TerrainFileError(
            image_path,
            f"is in CRS {image.crs.to_proj4()!r} but the DEM {dem_path.name} is in {dem.crs.to_proj4()!r}; "
            "reproject one onto the other's CRS (gdalwarp -t_srs)",
        )
    mine, theirs = image.bounds, dem.bounds
    west, south = max(mine[0], theirs[0]), max(mine[1], theirs[1])
    east, north = min(mine[2], theirs[2]), min(mine[3], theirs[3])
    if west >= east or south >= north:
        raise TerrainFileError(
            image_path,
            f"does not overlap the DEM {dem_path.name}: the image covers {_extent_text(mine)}, the DEM {_extent_text(theirs)}",
        )
    cell_m = meters_per_pixel * cell_px
    rows, cols = math.floor((north - south) / cell_m + 1e-9), math.floor((east - west) / cell_m + 1e-9)
    if min(rows, cols) < 2:
        raise TerrainFileError(
            image_path,
            f"overlaps the DEM {dem_path.name} over {east - west:.1f} x {north - south:.1f} m only, less than 2x2 cells of {cell_m:g} m",
        )
    pixels = rows * cols * cell_px**2
    if pixels > max_pixels:
        raise TerrainFileError(
            image_path,
            f"and the DEM {dem_path.name} would make {pixels / 1e6:.0f} megapixels at {meters_per_pixel:g} m per pixel, above the "
            f"loaders' limit of {max_pixels / 1e6:.0f} megapixels; choose a larger meters_per_pixel",
        )
    return CellGrid(image.crs, west, north, meters_per_pixel, cell_px, rows, cols)


def _same_grid(source: Placement, grid: CellGrid) -> bool:
    t, p = source.transform, grid.meters_per_pixel
    close = (abs(t.a - p) + abs(t.e + p) + abs(t.c - grid.west) + abs(t.f - grid.north)) < SAME_GRID_TOLERANCE * p
    return close and source.shape == grid.shape_px


def _warp(values: np.ndarray, source: Placement, grid: CellGrid, method: str) -> np.ndarray:
    from rasterio.warp import Resampling, reproject

    out = np.zeros(grid.shape_px, dtype=np.float64)
    reproject(
        np.ascontiguousarray(values, dtype=np.float64), out,
        src_transform=source.transform, src_crs=source.crs, dst_transform=grid.pixel_transform, dst_crs=grid.crs,
        resampling=Resampling[method],
    )  # fmt: skip
    return out


def resample_image(gray: np.ndarray, source: Placement, grid: CellGrid) -> np.ndarray:
    """The [0, 1] gray image on the grid's pixels, by area-weighted average, quantised to 8 bits again."""
    if _same_grid(source, grid):
        return gray.copy()
    return imagery.to_8bit(_warp(gray, source, grid, "average"))


def resample_dem(dem: np.ndarray, source: Placement, grid: CellGrid) -> np.ndarray:
    """Elevations on the grid's pixels by bilinear interpolation; NaN where it would touch no-data or extrapolate."""
    if _same_grid(source, grid):
        return dem.copy()
    valid = np.isfinite(dem)
    filled = np.where(valid, dem, np.nanmedian(dem))
    heights = _warp(filled, source, grid, "bilinear")
    support = _warp(valid.astype(np.float64), source, grid, "bilinear")
    height, width = grid.shape_px
    p = grid.meters_per_pixel
    x = grid.west + (np.arange(width) + 0.5) * p
    y = grid.north - (np.arange(height) + 0.5) * p
    west, south, east, north = source.centre_bounds
    slack = SAME_GRID_TOLERANCE * p
    inside = ((y >= south - slack) & (y <= north + slack))[:, None] & ((x >= west - slack) & (x <= east + slack))[None, :]
    return np.where(inside & (support > 1.0 - 1e-9), heights, np.nan)


def colour_on_grid(image_path: Path, dem_path: Path, meters_per_pixel: float, cell_px: int, max_pixels: int) -> np.ndarray:
    """The image's red, green and blue in [0, 1], (H, W, 3), on the pixels :func:`coregister` puts the pair on.

    For figures: the planners see only the gray, but a reader knows the
    site by its colours.  Each band is resampled as the gray is (area-weighted
    average), so colour and gray pixels lie on the same ground.
    """
    pixels = read_with_rasterio(image_path, "reading the colour of an orbital image")
    if pixels.ndim != 3 or pixels.shape[2] < 3 or pixels.dtype != np.uint8:
        raise TerrainFileError(image_path, f"is not an 8-bit colour image (pixels {pixels.dtype}, shape {pixels.shape})")
    image_at = placement(image_path)
    grid = common_grid(image_at, placement(dem_path), meters_per_pixel, cell_px, image_path, dem_path, max_pixels)
    bands = [resample_image(pixels[:, :, band] / 255.0, image_at, grid) for band in range(3)]
    return np.stack(bands, axis=-1)


def coregister(
    image_path: Path,
    gray: np.ndarray,
    dem_path: Path,
    dem: np.ndarray,
    meters_per_pixel: float | None,
    cell_px: int,
    max_pixels: int,
) -> tuple[np.ndarray, np.ndarray, float, dict]:
    """(gray, DEM, metres per pixel, record) resampled onto the cells of the two files' overlap.

    ``gray`` and ``dem`` are the files' pixels as read; the pixel size is
    ``meters_per_pixel`` or, by default, the image's coarser pixel side (no
    image detail is invented).  The record holds the CRS, the transforms of
    the cell and pixel grids, each source's placement and the methods.
    """
    image_at, dem_at = placement(image_path), placement(dem_path)
    for path, at, values in ((image_path, image_at, gray), (dem_path, dem_at, dem)):
        if at.shape != values.shape:
            raise TerrainFileError(path, f"holds {values.shape} pixels but its georeferencing describes {at.shape}")
    if meters_per_pixel is None:
        meters_per_pixel = max(image_at.transform.a, -image_at.transform.e)
    grid = common_grid(image_at, dem_at, float(meters_per_pixel), cell_px, image_path, dem_path, max_pixels)
    record = {
        **grid.record(),
        "image": image_at.record(),
        "dem": dem_at.record(),
        "resampling": {"image": "average (area-weighted)", "dem": "bilinear between pixel centres; no-data never interpolated"},
    }
    return resample_image(gray, image_at, grid), resample_dem(dem, dem_at, grid), float(meters_per_pixel), record
