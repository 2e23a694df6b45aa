"""What an orbital image of a DEM looks like: hillshading, cast shadows, the camera's gray levels, Canny edges.

One module for every image made or read here, so that the synthetic
generator (:mod:`terrain.mars`), the real-image loaders
(:mod:`terrain.loaders`) and the perception baseline
(:mod:`terrain.perception`) render and read images the same way.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit

from .params import in_range

#: Reflectance of flat, lit ground maps to this gray level.
FLAT_GRAY = 0.45
#: Canny's hysteresis thresholds (8-bit gray levels) and pre-blur (pixels) for the edge channel.
DEFAULT_CANNY_THRESHOLDS = (30.0, 70.0)
DEFAULT_CANNY_BLUR_PX = 1.0


@njit(cache=True)
def _cast_shadows(dem, step_row, step_col, rise_per_step):
    """True where the sun is visible: march from each pixel towards the sun
    one pixel at a time and test whether the terrain rises above the ray."""
    h, w = dem.shape
    top = dem.max()
    lit = np.ones((h, w), dtype=np.bool_)
    for r in range(h):
        for c in range(w):
            z = dem[r, c]
            y = r + 0.0
            x = c + 0.0
            while True:
                y += step_row
                x += step_col
                z += rise_per_step
                if z > top:
                    break
                iy = int(math.floor(y + 0.5))
                ix = int(math.floor(x + 0.5))
                if iy < 0 or iy >= h or ix < 0 or ix >= w:
                    break
                if dem[iy, ix] > z:
                    lit[r, c] = False
                    break
    return lit


def hillshade(
    dem: np.ndarray, meters_per_pixel: float, azimuth_deg: float, elevation_deg: float, ambient: float, shadows: bool = True
) -> np.ndarray:
    """Reflectance of a Lambertian surface under the sun, with diffuse sky light and (optionally) cast shadows.

    Azimuth is clockwise from north (up the image); elevation above the horizon.
    """
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    d_row, d_col = np.gradient(dem, meters_per_pixel)
    # Normal (east, north, up) = (-dz/dx, -dz/dnorth, 1); north is up the image, so dz/dnorth = -dz/drow.
    sun = (math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el))
    lambert = (-d_col * sun[0] + d_row * sun[1] + sun[2]) / np.sqrt(1.0 + d_row**2 + d_col**2)
    if not shadows:
        return ambient + (1.0 - ambient) * np.clip(lambert, 0.0, None)
    lit = _cast_shadows(dem, -math.cos(az), math.sin(az), math.tan(el) * meters_per_pixel)
    return ambient + (1.0 - ambient) * np.clip(lambert, 0.0, None) * lit


def flat_reflectance(ambient: float, elevation_deg: float) -> float:
    """What :func:`hillshade` gives flat ground in the sun: the reflectance that :func:`camera_gray` maps to FLAT_GRAY."""
    return ambient + (1.0 - ambient) * math.sin(math.radians(elevation_deg))


def to_8bit(gray: np.ndarray) -> np.ndarray:
    """A gray image clipped to [0, 1] and quantised to 256 levels, as a camera product stores it."""
    return np.rint(np.clip(gray, 0.0, 1.0) * 255.0) / 255.0


def camera_gray(
    reflectance: np.ndarray,
    ambient: float,
    elevation_deg: float,
    albedo: np.ndarray | float = 1.0,
    noise: np.ndarray | float = 0.0,
) -> np.ndarray:
    """The 8-bit gray image a camera records of ``reflectance`` (from :func:`hillshade`) on ground of ``albedo``.

    Exposure is set so that flat, lit ground of unit albedo is FLAT_GRAY;
    ``noise`` (gray levels) is added before quantising.
    """
    return to_8bit(FLAT_GRAY * albedo * reflectance / flat_reflectance(ambient, elevation_deg) + noise)


def canny_edges(
    gray: np.ndarray,
    low: float = DEFAULT_CANNY_THRESHOLDS[0],
    high: float = DEFAULT_CANNY_THRESHOLDS[1],
    blur_sigma: float = DEFAULT_CANNY_BLUR_PX,
) -> np.ndarray:
    """Canny edge map (0/1 float32) of a [0, 1] gray image, after a Gaussian blur of ``blur_sigma`` px.

    A blur wider than the image is refused: it would flatten the image, and its kernel take minutes.
    """
    image = np.clip(np.rint(np.asarray(gray) * 255.0), 0, 255).astype(np.uint8)
    blur_sigma = in_range(blur_sigma, "canny_blur_px", 0.0, float(max(image.shape)))
    if blur_sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), sigmaX=blur_sigma)
    return (cv2.Canny(image, float(low), float(high), L2gradient=True) > 0).astype(np.float32)
