"""``mars-synth-v1``: synthetic Mars-like terrain, an orbital image of it, and its slope-derived cost grid.

The elevation model (DEM) is the sum of

* a spectral fractal surface (power spectrum ~ f^-(2H+2), Hurst exponent H)
  scaled to a chosen RMS slope;
* craters whose diameters follow a truncated power law, N(>=D) ~ D^-b, each a
  simple bowl (depth/diameter 0.14-0.2) with a raised rim and an ejecta
  blanket thinning as (r/R)^-3; a fraction of them are older and degraded by
  topographic diffusion of their own relief;
* rocks drawn from the Golombek-Rapp abundance model: the fraction of ground
  covered by rocks of diameter >= D is k * exp(-q D) with q = 1.79 + 0.152/k.

The orbital image is the DEM hillshaded under a recorded sun (Lambert shading
and cast shadows with a diffuse sky term), times a low-frequency albedo
field, plus sensor noise, quantised to 8 bits.  A Canny edge image is added as
a second channel.  The planning grid groups ``cell_px`` x ``cell_px`` pixels
and applies the slope rule of :mod:`terrain.slope`: what the learned planners
see is the image; the cost grid is ground truth for labels and scoring.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from . import imagery
from . import slope as slope_rule
from .generators import grid_shape, register_generator
from .grid import Terrain, TerrainError
from .params import in_range, number_pair, positive_integer, positive_number

#: The most craters, or rocks, one scene may expect: more describe no real ground and would exhaust memory.
MAX_FEATURES = 1_000_000
#: Diameter (m) at which ``crater_density`` counts craters, N(>= 10 m) per km^2.
CRATER_REFERENCE_DIAMETER_M = 10.0
#: Rocks as half-ellipsoids whose height is this fraction of their diameter.
ROCK_HEIGHT_RATIO = 0.5
#: The ejecta blanket ends at this many crater radii.
EJECTA_EXTENT = 3.0


@dataclass(frozen=True)
class MarsScene:
    """Everything a synthesis produced, beyond what :class:`Terrain` keeps.

    ``craters`` is (n, 5): row, col (pixels), diameter (m), depth (m),
    degradation (0 fresh .. 1 most diffused); ``rocks`` is (m, 3): row, col
    (pixels), diameter (m).
    """

    dem: np.ndarray
    gray: np.ndarray
    edges: np.ndarray
    cost: np.ndarray
    max_slope: np.ndarray
    craters: np.ndarray
    rocks: np.ndarray
    sun_azimuth_deg: float
    sun_elevation_deg: float


# ----------------------------------------------------------------- base surface


def fractal_surface(rng: np.random.Generator, shape: tuple[int, int], hurst: float) -> np.ndarray:
    """A zero-mean Gaussian surface with power spectrum ~ f^-(2H+2), unit RMS height."""
    hurst = in_range(hurst, "hurst", 0.0, 1.0, open_low=True, open_high=True)
    f_row = np.fft.fftfreq(shape[0])[:, None]
    f_col = np.fft.rfftfreq(shape[1])[None, :]
    frequency = np.hypot(f_row, f_col)
    frequency[0, 0] = np.inf
    amplitude = frequency ** -(hurst + 1.0)
    spectrum = (rng.standard_normal(amplitude.shape) + 1j * rng.standard_normal(amplitude.shape)) * amplitude
    surface = np.fft.irfft2(spectrum, s=shape)
    surface -= surface.mean()
    return surface / max(float(surface.std()), 1e-12)


def rms_slope_deg(dem: np.ndarray, meters_per_pixel: float) -> float:
    """RMS slope, atan(sqrt(mean |grad z|^2)), in degrees."""
    d_row, d_col = np.gradient(dem, meters_per_pixel)
    return math.degrees(math.atan(math.sqrt(float(np.mean(d_row**2 + d_col**2)))))


# ---------------------------------------------------------------------- craters


def crater_expected_count(area_km2: float, density: float, sfd_slope: float, d_min: float, d_max: float) -> float:
    """Mean number of craters with d_min <= D < d_max under N(>=D) = density (D / 10 m)^-b per km^2."""
    ref = CRATER_REFERENCE_DIAMETER_M
    return area_km2 * density * ((d_min / ref) ** -sfd_slope - (d_max / ref) ** -sfd_slope)


def sample_crater_diameters(rng: np.random.Generator, n: int, sfd_slope: float, d_min: float, d_max: float) -> np.ndarray:
    """n diameters from the power law N(>=D) ~ D^-b truncated to [d_min, d_max) (inverse CDF)."""
    u = rng.random(n)
    tail = (d_min / d_max) ** sfd_slope
    return d_min * (1.0 - u * (1.0 - tail)) ** (-1.0 / sfd_slope)


@njit(cache=True, inline="always")
def crater_height(rho: float, depth: float, rim: float) -> float:
    """Height (m) above the pre-impact surface at ``rho`` crater radii from the centre.

    Inside: a parabolic bowl from ``rim - depth`` at the centre to ``rim`` at
    the crest; outside: ejecta thinning as rho^-3, shifted to reach zero at
    :data:`EJECTA_EXTENT` radii.
    """
    if rho <= 1.0:
        return rim - depth + depth * rho * rho
    if rho >= EJECTA_EXTENT:
        return 0.0
    floor = EJECTA_EXTENT**-3
    return rim * (rho**-3 - floor) / (1.0 - floor)


@njit(cache=True)
def _stamp_craters(dem, rows, cols, radii, depths, rims):
    """Add each crater's relief to ``dem`` (pixel units for position and radius)."""
    h, w = dem.shape
    for i in range(rows.shape[0]):
        reach = EJECTA_EXTENT * radii[i]
        r0 = max(0, int(math.floor(rows[i] - reach)))
        r1 = min(h, int(math.ceil(rows[i] + reach)) + 1)
        c0 = max(0, int(math.floor(cols[i] - reach)))
        c1 = min(w, int(math.ceil(cols[i] + reach)) + 1)
        for r in range(r0, r1):
            for c in range(c0, c1):
                rho = math.hypot(r + 0.5 - rows[i], c + 0.5 - cols[i]) / radii[i]
                if rho < EJECTA_EXTENT:
                    dem[r, c] += crater_height(rho, depths[i], rims[i])


def _add_degraded_crater(dem: np.ndarray, row: float, col: float, radius: float, depth: float, rim: float, sigma: float) -> None:
    """Add one crater whose relief has diffused: its profile blurred by a Gaussian of ``sigma`` pixels."""
    margin = int(math.ceil(EJECTA_EXTENT * radius + 3.0 * sigma)) + 1
    r0, c0 = int(math.floor(row)) - margin, int(math.floor(col)) - margin
    patch = np.zeros((2 * margin + 1, 2 * margin + 1))
    one = np.ones(1)
    _stamp_craters(patch, one * (row - r0), one * (col - c0), one * radius, one * depth, one * rim)
    patch = cv2.GaussianBlur(patch, (0, 0), sigmaX=sigma, borderType=cv2.BORDER_CONSTANT)
    h, w = dem.shape
    pr0, pc0 = max(0, -r0), max(0, -c0)
    dr0, dc0 = max(0, r0), max(0, c0)
    dr1, dc1 = min(h, r0 + patch.shape[0]), min(w, c0 + patch.shape[1])
    if dr1 > dr0 and dc1 > dc0:
        dem[dr0:dr1, dc0:dc1] += patch[pr0 : pr0 + dr1 - dr0, pc0 : pc0 + dc1 - dc0]


# ------------------------------------------------------------------------ rocks


def golombek_q(k: float) -> float:
    """Exponent q of the Golombek-Rapp model for rock abundance k."""
    return 1.79 + 0.152 / k


def rock_area_fraction(k: float, d_min: float, d_max: float) -> float:
    """Fraction of ground covered by rocks with d_min <= D < d_max: F(d_min) - F(d_max)."""
    q = golombek_q(k)
    return k * (math.exp(-q * d_min) - math.exp(-q * d_max))


def _rock_cumulative_table(k: float, d_min: float, d_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Diameters and the number of rocks per m^2 with diameter >= each, on a fine grid.

    The number density follows from the area law: dN = -dF / (pi D^2 / 4).
    """
    q = golombek_q(k)
    diameters = np.geomspace(d_min, d_max, 1025)
    density = 4.0 * k * q * np.exp(-q * diameters) / (math.pi * diameters**2)
    pieces = 0.5 * (density[1:] + density[:-1]) * np.diff(diameters)
    at_least = np.concatenate([np.cumsum(pieces[::-1])[::-1], [0.0]])
    return diameters, at_least


def feature_count(rng: np.random.Generator, mean: float, what: str, density: str) -> int:
    """A Poisson count of craters or rocks, refused above :data:`MAX_FEATURES` expected in one scene."""
    if not mean <= MAX_FEATURES:  # NaN included
        raise TerrainError(
            f"these parameters expect {mean:,.0f} {what} in one scene, above the limit of {MAX_FEATURES:,}; "
            f"lower {density}, meters_per_pixel or size"
        )
    return int(rng.poisson(mean))


def sample_rocks(rng: np.random.Generator, area_m2: float, k: float, d_min: float, d_max: float) -> np.ndarray:
    """Diameters (m) of the rocks on ``area_m2`` of ground: Poisson count, inverse-CDF sizes."""
    diameters, at_least = _rock_cumulative_table(k, d_min, d_max)
    n = feature_count(rng, at_least[0] * area_m2, "rocks", "rock_abundance")
    u = rng.random(n) * at_least[0]
    return np.interp(u, at_least[::-1], diameters[::-1])


@njit(cache=True)
def _stamp_rocks(dem, rows, cols, radii, heights):
    """Raise each rock as a half-ellipsoid; a rock replaces lower ground, it does not stack."""
    h, w = dem.shape
    for i in range(rows.shape[0]):
        r0 = max(0, int(math.floor(rows[i] - radii[i])))
        r1 = min(h, int(math.ceil(rows[i] + radii[i])) + 1)
        c0 = max(0, int(math.floor(cols[i] - radii[i])))
        c1 = min(w, int(math.ceil(cols[i] + radii[i])) + 1)
        base = dem[min(h - 1, max(0, int(rows[i]))), min(w - 1, max(0, int(cols[i])))]
        for r in range(r0, r1):
            for c in range(c0, c1):
                d = math.hypot(r + 0.5 - rows[i], c + 0.5 - cols[i]) / radii[i]
                if d < 1.0:
                    top = base + heights[i] * math.sqrt(1.0 - d * d)
                    if top > dem[r, c]:
                        dem[r, c] = top


# ------------------------------------------------------------------- rendering


def render_gray(
    rng: np.random.Generator,
    dem: np.ndarray,
    meters_per_pixel: float,
    azimuth_deg: float,
    elevation_deg: float,
    ambient: float,
    albedo_contrast: float,
    sensor_noise: float,
) -> np.ndarray:
    """The orbital gray image in [0, 1]: the hillshaded DEM on a low-frequency albedo field, with sensor noise, in 8 bits."""
    reflectance = imagery.hillshade(dem, meters_per_pixel, azimuth_deg, elevation_deg, ambient)
    albedo = np.clip(1.0 + albedo_contrast * fractal_surface(rng, dem.shape, 0.95), 0.3, None)
    noise = sensor_noise * rng.standard_normal(dem.shape)
    return imagery.camera_gray(reflectance, ambient, elevation_deg, albedo, noise)


# ------------------------------------------------------------------- synthesis


def _draw(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(bounds[0]) if bounds[0] == bounds[1] else float(rng.uniform(bounds[0], bounds[1]))


def synthesize(
    rng: np.random.Generator,
    size: int | tuple[int, int] = 128,
    cell_px: int = 4,
    meters_per_pixel: float = 0.5,
    hurst: float = 0.8,
    base_rms_slope_deg: float = 3.0,
    crater_density: float = 400.0,
    crater_sfd_slope: float = 2.0,
    crater_diameter_m: tuple[float, float] = (2.0, 60.0),
    depth_ratio: tuple[float, float] = (0.14, 0.2),
    rim_ratio: float = 0.04,
    degraded_fraction: float = 0.6,
    rock_abundance: float = 0.08,
    rock_diameter_m: tuple[float, float] = (1.0, 4.0),
    sun_azimuth_deg: tuple[float, float] = (0.0, 360.0),
    sun_elevation_deg: tuple[float, float] = (25.0, 50.0),
    ambient: float = 0.2,
    albedo_contrast: float = 0.08,
    sensor_noise: float = 0.012,
    canny_thresholds: tuple[float, float] = imagery.DEFAULT_CANNY_THRESHOLDS,
    canny_blur_px: float = imagery.DEFAULT_CANNY_BLUR_PX,
    max_slope_deg: float = slope_rule.DEFAULT_MAX_SLOPE_DEG,
    slope_cost: float = slope_rule.DEFAULT_SLOPE_COST,
) -> MarsScene:
    """Build one scene: DEM, gray image, edges and slope-rule costs (``size`` in pixels).

    Lengths are metres; ``crater_density`` counts craters >= 10 m per km^2;
    ``rock_abundance`` is Golombek's k; ``(low, high)`` ranges are drawn per
    scene (give ``(x, x)`` for a fixed value).
    """
    shape = grid_shape(size)
    cell_px = positive_integer(cell_px, "cell_px")
    if shape[0] % cell_px or shape[1] % cell_px or min(shape) < 2 * cell_px:
        raise TerrainError(f"an image of {shape[0]}x{shape[1]} px must split into at least 2x2 cells of {cell_px} px")
    mpp = positive_number(meters_per_pixel, "meters_per_pixel")
    d_lo, d_hi = number_pair(crater_diameter_m, "crater_diameter_m", 1e-6)
    if d_lo == d_hi:
        raise TerrainError(f"crater_diameter_m needs low < high; got {crater_diameter_m!r}")
    depth_lo, depth_hi = number_pair(depth_ratio, "depth_ratio", 0.0, 1.0)
    rock_lo, rock_hi = number_pair(rock_diameter_m, "rock_diameter_m", 1e-6)
    degraded_fraction = in_range(degraded_fraction, "degraded_fraction", 0.0, 1.0)
    rock_abundance = in_range(rock_abundance, "rock_abundance", 0.0, 1.0, open_high=True)
    ambient = in_range(ambient, "ambient", 0.0, 1.0, open_high=True)
    albedo_contrast = positive_number(albedo_contrast, "albedo_contrast", allow_zero=True)
    azimuth = _draw(rng, number_pair(sun_azimuth_deg, "sun_azimuth_deg", 0.0, 360.0))
    elevation = _draw(rng, number_pair(sun_elevation_deg, "sun_elevation_deg", 1.0, 90.0))
    low, high = number_pair(canny_thresholds, "canny_thresholds", 0.0, 1e4)
    slope_scale = math.tan(math.radians(in_range(base_rms_slope_deg, "base_rms_slope_deg", 0.0, 90.0, open_high=True)))

    base = fractal_surface(rng, shape, hurst)
    dem = base * (slope_scale / max(math.tan(math.radians(rms_slope_deg(base, mpp))), 1e-12))

    area_km2 = shape[0] * shape[1] * mpp * mpp * 1e-6
    mean = crater_expected_count(
        area_km2,
        positive_number(crater_density, "crater_density", allow_zero=True),
        in_range(crater_sfd_slope, "crater_sfd_slope", 0.0, 10.0, open_low=True),
        d_lo,
        d_hi,
    )
    n = feature_count(rng, mean, "craters", "crater_density")
    diameters = sample_crater_diameters(rng, n, crater_sfd_slope, d_lo, d_hi)
    rows, cols = rng.uniform(0, shape[0], n), rng.uniform(0, shape[1], n)
    depths = diameters * rng.uniform(depth_lo, depth_hi, n)
    rims = diameters * positive_number(rim_ratio, "rim_ratio", allow_zero=True)
    degradation = np.where(rng.random(n) < degraded_fraction, rng.uniform(0.2, 1.0, n), 0.0)
    radii_px = diameters / (2.0 * mpp)
    fresh = degradation == 0.0
    _stamp_craters(dem, rows[fresh], cols[fresh], radii_px[fresh], depths[fresh], rims[fresh])
    for i in np.flatnonzero(~fresh):
        _add_degraded_crater(dem, rows[i], cols[i], radii_px[i], depths[i], rims[i], 0.4 * degradation[i] * radii_px[i])

    rock_d = (
        sample_rocks(rng, shape[0] * shape[1] * mpp * mpp, rock_abundance, rock_lo, rock_hi)
        if rock_abundance > 0
        else np.zeros(0)
    )
    rock_rows, rock_cols = rng.uniform(0, shape[0], len(rock_d)), rng.uniform(0, shape[1], len(rock_d))
    _stamp_rocks(dem, rock_rows, rock_cols, rock_d / (2.0 * mpp), ROCK_HEIGHT_RATIO * rock_d)

    gray = render_gray(
        rng,
        dem,
        mpp,
        azimuth,
        elevation,
        ambient,
        albedo_contrast,
        positive_number(sensor_noise, "sensor_noise", allow_zero=True),
    )
    edges = imagery.canny_edges(gray, low, high, canny_blur_px)
    cost, steepest = slope_rule.slope_cost(dem, mpp, int(cell_px), max_slope_deg, slope_cost)
    return MarsScene(
        dem=dem,
        gray=gray.astype(np.float32),
        edges=edges,
        cost=cost,
        max_slope=steepest,
        craters=np.column_stack([rows, cols, diameters, depths, degradation]),
        rocks=np.column_stack([rock_rows, rock_cols, rock_d]),
        sun_azimuth_deg=azimuth,
        sun_elevation_deg=elevation,
    )


def mars_synth(rng: np.random.Generator, **params: object) -> Terrain:
    """A synthetic Mars scene as a Terrain with image channels (gray, edges).

    Takes the parameters of :func:`synthesize`. ``size`` is the image in
    pixels (one side or (rows, cols)); the grid has ``size / cell_px`` cells.
    Ranges (``sun_*``, ``depth_ratio``) are drawn per map and the drawn sun
    recorded in ``spec``.  Crater counts use ``crater_density`` = N(>= 10 m)
    per km^2 with cumulative slope ``crater_sfd_slope``; ``rock_abundance`` is
    Golombek's k.  Cells steeper than ``max_slope_deg`` are obstacles; others
    cost 1 + slope_cost * (s / max_slope_deg)^2.
    """
    bound = inspect.signature(synthesize).bind(rng, **params)
    bound.apply_defaults()
    scene = synthesize(rng, **params)
    meters_per_pixel, cell_px = float(bound.arguments["meters_per_pixel"]), int(bound.arguments["cell_px"])
    spec = {
        "meters_per_pixel": meters_per_pixel,
        "sun": {"azimuth_deg": scene.sun_azimuth_deg, "elevation_deg": scene.sun_elevation_deg},
        "craters": len(scene.craters),
        "rocks": len(scene.rocks),
        "channels": ["gray", "edges"],
        "obstacle_fraction": float(np.mean(~np.isfinite(scene.cost))),
    }
    image = np.stack([scene.gray, scene.edges])
    return Terrain(scene.cost, image, cell_px=cell_px, meters_per_cell=meters_per_pixel * cell_px, spec=spec)


mars_synth.__signature__ = inspect.signature(synthesize)  # type: ignore[attr-defined]
register_generator(
    "mars-synth-v1",
    "Mars-like DEM (fractal + power-law craters + Golombek rocks), hillshaded image + Canny edges, slope-rule costs",
)(mars_synth)
