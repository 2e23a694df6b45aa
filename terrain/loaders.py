"""Real data to Terrain: occupancy pictures, orbital images with co-registered DEMs, HiRISE DTMs.

* :func:`load_occupancy` -- a PNG (or any image OpenCV reads) where black means
  obstacle becomes a uniform-cost grid.
* :func:`load_orbital` -- an orbital image (PNG/TIFF, 8 or 16 bit, gray or
  colour, which becomes BT.601 luma) and a DEM become a Terrain with the
  (gray, edges) channels of ``mars-synth-v1`` and costs from the same slope
  rule (:mod:`terrain.slope`).  Two georeferenced files are co-registered
  through their georeferencing (:mod:`terrain.georef`); plain files must
  share one pixel grid.  The DEM is a float (or integer) TIFF/GeoTIFF in
  metres, read with tifffile, or a HiRISE DTM in PDS ``.IMG`` form.  rasterio,
  from the optional ``geo`` extra, reads PDS, the TIFF codecs tifffile lacks
  (LZW, the floating-point predictor) and georeferencing.  Without an image,
  the DEM is hillshaded instead (:mod:`terrain.imagery`).

Every problem a user can cause -- a missing, unreadable or mismatched file,
or values that cannot be elevations -- raises :class:`TerrainFileError`
naming the file and what is wrong with it.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np

from . import imagery
from . import slope as slope_rule
from .georef import coregister, read_with_rasterio, require_rasterio
from .grid import Terrain, TerrainFileError, file_sha256
from .params import in_range, positive_integer

#: Elevations at or below this are "no data" markers (HiRISE DTMs use -3.4028e38).
NODATA_BELOW = -1e30
#: No DEM of one planet spans more than this many metres of relief (Mars: about 30 km).
MAX_RELIEF_M = 40_000.0
#: An occupancy picture with more mid-gray pixels than this is probably not one.
MAX_MID_GRAY = 0.2
PDS_SUFFIXES = {".img", ".lbl"}
TIFF_SUFFIXES = {".tif", ".tiff"}
#: Images above this many pixels are refused from their header, before any decoding: a small
#: compressed file can claim a size whose pixels would not fit in memory (a decompression bomb).
MAX_PIXELS = 100_000_000
#: Leading bytes of the image formats whose size is read from the header (TIFF: tifffile).
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_TIFF_MAGIC = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")
#: JPEG start-of-frame markers (every SOFn but DHT C4, JPG C8 and DAC CC): they carry the size.
_JPEG_FRAME_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
#: GeoTIFF tags: ModelPixelScale (pixel size in CRS units) and GDAL's no-data value.
_MODEL_PIXEL_SCALE = 33550
_GDAL_NODATA = 42113
#: GeoTIFF tags that place pixels on the ground: ModelTiepoint and ModelTransformation.
_PLACEMENT_TAGS = (33922, 34264)
#: Baseline TIFF tags that say how stored values become the picture, and the two interpretations that need work.
_BITS_PER_SAMPLE, _PHOTOMETRIC, _COLOR_MAP = 258, 262, 320
_MIN_IS_WHITE, _PALETTE = 0, 3
_KEPT_TAGS = (_MODEL_PIXEL_SCALE, _GDAL_NODATA, _PHOTOMETRIC, _COLOR_MAP)
#: ITU-R BT.601 luma weights of R, G and B: how a colour orbital image becomes the gray channel.
LUMA_WEIGHTS = (0.299, 0.587, 0.114)
#: Sky light of the stand-in image hillshaded from a DEM when no orbital image is given.
HILLSHADE_AMBIENT = 0.2


# ---------------------------------------------------------------------- reading


def existing_file(path: str | Path) -> Path:
    """``path`` as a Path, after checking it names a regular file (the error says what it is instead)."""
    path = Path(path)
    if not path.exists():
        raise TerrainFileError(path, "no such file")
    if not path.is_file():
        raise TerrainFileError(path, "is not a regular file")
    return path


def _file_record(path: Path) -> dict:
    return {"file": path.name, "sha256": file_sha256(path)}


def _check_pixels(path: Path, rows: int, cols: int) -> None:
    """Refuse an image whose header claims more than :data:`MAX_PIXELS` pixels."""
    if rows * cols > MAX_PIXELS:
        raise TerrainFileError(
            path,
            f"is {rows}x{cols} px ({rows * cols / 1e6:.0f} megapixels), above the loaders' limit of {MAX_PIXELS / 1e6:.0f} "
            "megapixels (terrain.loaders.MAX_PIXELS); crop or downsample it",
        )


def _jpeg_size(handle: BinaryIO) -> tuple[int, int] | None:
    """(rows, cols) from a JPEG's start-of-frame segment, walking the segments without decoding any."""
    handle.seek(2)
    while True:
        marker = handle.read(2)
        if len(marker) < 2 or marker[0] != 0xFF:
            return None
        while marker[1] == 0xFF:  # fill bytes may precede any marker (ITU-T T.81, B.1.1.2)
            marker = marker[1:] + handle.read(1)
            if len(marker) < 2:
                return None
        if marker[1] in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            continue
        length = handle.read(2)
        if len(length) < 2:
            return None
        if marker[1] in _JPEG_FRAME_MARKERS:
            frame = handle.read(5)
            return (int.from_bytes(frame[1:3], "big"), int.from_bytes(frame[3:5], "big")) if len(frame) == 5 else None
        handle.seek(int.from_bytes(length, "big") - 2, 1)


def _header_size(path: Path) -> tuple[int, int] | None:
    """(rows, cols) of a PNG, JPEG or BMP file from its header; None for another format or a short header."""
    with path.open("rb") as handle:
        head = handle.read(26)
        if head.startswith(_PNG_MAGIC) and head[12:16] == b"IHDR" and len(head) >= 24:
            return int.from_bytes(head[20:24], "big"), int.from_bytes(head[16:20], "big")
        if head.startswith(b"\xff\xd8"):
            return _jpeg_size(handle)
        if head.startswith(b"BM") and len(head) >= 26:
            if int.from_bytes(head[14:18], "little") == 12:  # OS/2 core header: 16-bit sizes
                return int.from_bytes(head[20:22], "little"), int.from_bytes(head[18:20], "little")
            return abs(int.from_bytes(head[22:26], "little", signed=True)), int.from_bytes(head[18:22], "little", signed=True)
    return None


def _codec_missing(page: object) -> str:
    """The compression (and predictor) of a TIFF page that tifffile cannot decode here, or ''.

    Without the imagecodecs package tifffile decodes DEFLATE, LZMA and
    PackBits but not LZW, JPEG or the floating-point predictor, which real
    GeoTIFF products (USGS DEMs) use; those go through rasterio instead.
    """
    from tifffile import TIFF

    missing = []
    try:
        TIFF.DECOMPRESSORS[page.compression]
    except KeyError:
        missing.append(f"is {_tag_name(page.compression)}-compressed")
    if page.predictor > 1:
        try:
            TIFF.UNPREDICTORS[page.predictor]
        except KeyError:
            missing.append(f"uses the {_tag_name(page.predictor)} predictor")
    return " and ".join(missing)


def _tag_name(value: object) -> str:
    """A TIFF enumeration's name; tifffile gives a bare int for a code it does not know."""
    return getattr(value, "name", f"unknown code {value}")


@contextlib.contextmanager
def _opened_tiff(path: Path) -> Iterator[Any]:
    """The TIFF open in tifffile, its log lines about damaged tags held back: what matters is raised, in one line."""
    import tifffile

    logger = logging.getLogger("tifffile")
    level = logger.level
    logger.setLevel(logging.CRITICAL)  # tifffile logs a damaged tag it skips as an ERROR, and reads on
    try:
        with tifffile.TiffFile(path) as tif:
            yield tif
    finally:
        logger.setLevel(level)


def _read_tiff(path: Path) -> tuple[np.ndarray, dict]:
    """Pixels ((H, W) or (H, W, samples)) and the ModelPixelScale and GDAL_NODATA tags of a TIFF's first image."""
    try:
        with _opened_tiff(path) as tif:
            page = tif.pages[0]
            _check_pixels(path, int(page.imagelength), int(page.imagewidth))
            tags = {tag.code: tag.value for tag in page.tags.values() if tag.code in _KEPT_TAGS}
            tags[_BITS_PER_SAMPLE] = page.bitspersample
            missing = _codec_missing(page)
            if not missing:
                try:
                    pixels = page.asarray()
                except ImportError:  # a codec tifffile lists but whose Python module is absent (zstd)
                    missing = f"is {_tag_name(page.compression)}-compressed"
                else:
                    return (np.moveaxis(pixels, 0, -1) if page.axes.startswith("S") else pixels), tags
    except TerrainFileError:
        raise
    except Exception as error:  # a damaged file fails inside whichever codec reads it (zlib, lzma, struct, ...)
        raise TerrainFileError(path, f"not a readable TIFF ({type(error).__name__}: {error})") from None
    return read_with_rasterio(path, f"{missing}; decoding it"), tags


def _as_displayed(path: Path, pixels: np.ndarray, tags: dict) -> np.ndarray:
    """The picture a TIFF viewer shows: palette indices through the colour map (RGB), white-is-zero values inverted.

    1-bit (bilevel) pixels become 8-bit black and white.
    """
    photometric = tags.get(_PHOTOMETRIC)
    if pixels.dtype == bool:
        white = ~pixels if photometric == _MIN_IS_WHITE else pixels
        return white.astype(np.uint8) * 255
    if photometric == _PALETTE:
        colour_map = np.asarray(tags.get(_COLOR_MAP, ()))
        if pixels.ndim != 2 or colour_map.ndim != 2 or colour_map.shape[0] != 3 or pixels.max() >= colour_map.shape[1]:
            raise TerrainFileError(path, "is a palette TIFF whose colour map does not cover its pixel values")
        return np.moveaxis(colour_map[:, pixels], 0, -1)
    if photometric == _MIN_IS_WHITE:
        if not np.issubdtype(pixels.dtype, np.unsignedinteger):
            raise TerrainFileError(path, f"stores {pixels.dtype} pixels as white-is-zero; expected unsigned integers")
        return (2 ** int(tags[_BITS_PER_SAMPLE]) - 1 - pixels).astype(pixels.dtype)
    return pixels


def _is_georeferenced(path: Path) -> bool:
    """Whether a file says where its pixels lie: a GeoTIFF with a tiepoint or transformation, or a PDS product."""
    if path.suffix.lower() in PDS_SUFFIXES:
        return True
    with path.open("rb") as handle:
        if handle.read(4) not in _TIFF_MAGIC:
            return False
    try:
        with _opened_tiff(path) as tif:
            return any(code in tif.pages[0].tags for code in _PLACEMENT_TAGS)
    except Exception:  # damaged in any way: not readable as georeferenced; reading it then says what is wrong
        return False


def _read_raster(path: Path) -> np.ndarray:
    """Pixels of an image file as stored (2-D, or (H, W, C) for colour); the size is checked before decoding."""
    with path.open("rb") as handle:
        is_tiff = handle.read(4) in _TIFF_MAGIC
    if is_tiff or path.suffix.lower() in TIFF_SUFFIXES:
        return _as_displayed(path, *_read_tiff(path))
    size = _header_size(path)
    if size is None:
        raise TerrainFileError(path, "not a readable image (not a PNG, JPEG, BMP or TIFF file, or a corrupt header)")
    _check_pixels(path, *size)
    try:
        pixels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error as error:
        raise TerrainFileError(path, f"not a readable image (OpenCV: {error.err})") from None
    if pixels is None:
        raise TerrainFileError(path, "not a readable image (unknown format or corrupt data)")
    if pixels.ndim == 3 and pixels.shape[2] >= 3:
        pixels = pixels[..., 2::-1] if pixels.shape[2] == 3 else pixels[..., [2, 1, 0, 3]]  # BGR(A) -> RGB(A)
    return pixels


def _single_band(path: Path, pixels: np.ndarray, weights: tuple[float, float, float]) -> np.ndarray:
    """Gray pixels of the file's own type: colour (RGB) weighted by ``weights``; an alpha channel is ignored."""
    if pixels.ndim != 3:
        return pixels
    if pixels.shape[2] in (1, 2):  # gray, gray + alpha
        return pixels[..., 0]
    if pixels.shape[2] not in (3, 4):
        raise TerrainFileError(path, f"has {pixels.shape[2]} channels; expected gray, RGB or RGBA")
    gray = pixels[..., :3].astype(np.float64) @ np.asarray(weights)
    return (np.rint(gray) if np.issubdtype(pixels.dtype, np.integer) else gray).astype(pixels.dtype)


def _as_unit_gray(path: Path, pixels: np.ndarray, occupancy: bool) -> tuple[np.ndarray, str]:
    """Pixels scaled to [0, 1] (float64), and how: 8-bit by /255, others by a 0.1-99.9 % stretch.

    Colour becomes gray by the channel mean for occupancy pictures and by
    BT.601 luma (:data:`LUMA_WEIGHTS`) for orbital images; 16-bit occupancy
    pictures are scaled by /65535 rather than stretched.
    """
    pixels = _single_band(path, pixels, (1 / 3, 1 / 3, 1 / 3) if occupancy else LUMA_WEIGHTS)
    if pixels.ndim != 2 or min(pixels.shape) < 1:
        raise TerrainFileError(path, f"is not a 2-D image (array shape {pixels.shape})")
    if pixels.dtype == np.uint8:
        return pixels / 255.0, "uint8/255"
    if pixels.dtype == np.uint16 and occupancy:
        return pixels / 65535.0, "uint16/65535"
    if not (np.issubdtype(pixels.dtype, np.integer) or np.issubdtype(pixels.dtype, np.floating)):
        raise TerrainFileError(path, f"holds {pixels.dtype} pixels; expected 8- or 16-bit gray")
    values = pixels.astype(np.float64)
    if not np.isfinite(values).all():
        raise TerrainFileError(path, "contains NaN or infinite pixels")
    low, high = np.percentile(values, [0.1, 99.9])
    if high <= low:
        return np.clip(values, 0.0, 1.0), f"{pixels.dtype} constant"
    return np.clip((values - low) / (high - low), 0.0, 1.0), f"{pixels.dtype} stretch {low:g}..{high:g}"


def read_gray(path: str | Path) -> tuple[np.ndarray, str]:
    """An orbital image as float64 gray in [0, 1], quantised to 8 bits, and the scaling used.

    Colour images become gray by ITU-R BT.601 luma (0.299 R + 0.587 G +
    0.114 B, rounded to the file's integer type; alpha is ignored), the
    brightness a panchromatic camera would record, so the planners see the
    same kind of channel as on gray products.
    """
    path = existing_file(path)
    pixels = _read_raster(path)
    gray, scaling = _as_unit_gray(path, pixels, occupancy=False)
    if gray.max() == gray.min():
        raise TerrainFileError(path, f"is a constant image (every pixel {pixels.flat[0]}); there is nothing to see")
    if pixels.ndim == 3 and pixels.shape[2] > 1:
        scaling = f"BT.601 luma of {'RGBA' if pixels.shape[2] == 4 else 'RGB'}, {scaling}"
    return imagery.to_8bit(gray), scaling


def _read_pds(path: Path) -> tuple[np.ndarray, float | None, float | None]:
    rasterio = require_rasterio(path, "reading PDS .IMG DTMs")
    from rasterio.errors import RasterioIOError

    try:
        with rasterio.open(path) as source:
            _check_pixels(path, source.height, source.width)
            band = source.read(1, masked=True)
            georeferenced = source.crs is not None or not source.transform.is_identity
            res = tuple(abs(float(v)) for v in source.res) if georeferenced else None
    except RasterioIOError as error:
        raise TerrainFileError(path, f"not a readable PDS/GDAL raster ({error})") from None
    dem = np.ma.filled(band.astype(np.float64), np.nan)
    if res is None:
        return dem, None, None
    return dem, res[0], res[1]


def read_dem(path: str | Path, meters_per_pixel: float | None = None) -> tuple[np.ndarray, float]:
    """Elevations in metres (NaN = no data) and the pixel size in metres.

    The pixel size comes from ``meters_per_pixel`` when given, else from the
    file's georeferencing (GeoTIFF ModelPixelScale, or the PDS label).
    """
    path = existing_file(path)
    dem, sx, sy = _read_elevations(path)
    return dem, _pixel_size(path, meters_per_pixel, sx, sy)


def _read_elevations(path: Path) -> tuple[np.ndarray, float | None, float | None]:
    """Elevations (NaN = no data), checked to be plausible, and the file's pixel sides when it gives them."""
    suffix = path.suffix.lower()
    if suffix in PDS_SUFFIXES:
        dem, sx, sy = _read_pds(path)
    elif suffix in TIFF_SUFFIXES:
        raw, tags = _read_tiff(path)
        if not (np.issubdtype(raw.dtype, np.floating) or np.issubdtype(raw.dtype, np.integer)) or raw.dtype == bool:
            raise TerrainFileError(path, f"holds {raw.dtype} values; a DEM holds elevations in metres")
        dem = raw.astype(np.float64)
        if _GDAL_NODATA in tags:
            dem[dem == float(str(tags[_GDAL_NODATA]).strip("\x00 "))] = np.nan
        scale = tags.get(_MODEL_PIXEL_SCALE)
        sx, sy = (float(scale[0]), float(scale[1])) if scale is not None else (None, None)
    else:
        raise TerrainFileError(path, f"unsupported DEM format {path.suffix!r}; use a float TIFF/GeoTIFF or a PDS .IMG")
    if dem.ndim == 3 and dem.shape[-1] == 1:
        dem = dem[..., 0]
    if dem.ndim != 2:
        raise TerrainFileError(path, f"a DEM must be a single band; got array shape {dem.shape}")
    dem[~np.isfinite(dem) | (dem <= NODATA_BELOW)] = np.nan
    valid = dem[np.isfinite(dem)]
    if valid.size == 0:
        raise TerrainFileError(path, "has no valid elevation (every pixel is no-data)")
    relief = float(valid.max() - valid.min())
    if relief > MAX_RELIEF_M:
        raise TerrainFileError(
            path, f"spans {relief:.3g} m of relief; not elevations in metres (wrong units or an unmarked no-data value?)"
        )
    return dem, sx, sy


def _given_pixel_size(path: Path, given: float | None) -> float | None:
    if given is not None and not (isinstance(given, (int, float)) and math.isfinite(given) and given > 0):
        raise TerrainFileError(path, f"meters_per_pixel must be a positive number; got {given!r}")
    return None if given is None else float(given)


def _pixel_size(path: Path, given: float | None, sx: float | None, sy: float | None) -> float:
    if given is not None:
        return _given_pixel_size(path, given)
    if sx is None or sy is None:
        raise TerrainFileError(path, "carries no pixel size; pass meters_per_pixel")
    if not math.isclose(sx, sy, rel_tol=1e-3):
        raise TerrainFileError(path, f"has non-square pixels ({sx:g} x {sy:g}); resample it to square pixels")
    if sx < 1e-3:
        raise TerrainFileError(
            path, f"pixel size {sx:g} looks like degrees, not metres; reproject the DEM to a metric projection"
        )
    return sx


# ---------------------------------------------------------------------- loaders


def _crop(array: np.ndarray, cell_px: int) -> np.ndarray:
    return array[: array.shape[0] // cell_px * cell_px, : array.shape[1] // cell_px * cell_px]



def load_occupancy(path: str | Path, *, cell_px: int = 1, threshold: float = 0.5) -> Terrain:
    """An occupancy picture (black = obstacle) as a uniform-cost grid.

    A pixel darker than ``threshold`` (of full scale) is an obstacle; a cell
    of ``cell_px`` x ``cell_px`` pixels is an obstacle when any of its pixels
    is.  Colour pictures are averaged to gray; trailing rows and columns that
    do not fill a cell are cropped (and recorded in ``spec``).
    """
    cell_px = positive_integer(cell_px, "cell_px")
    threshold = in_range(threshold, "threshold", 0.0, 1.0, open_low=True, open_high=True)
    path = existing_file(path)
    gray, _ = _as_unit_gray(path, _read_raster(path), occupancy=True)
    mid = float(np.mean((gray > 0.25) & (gray < 0.75)))
    if mid > MAX_MID_GRAY:
        raise TerrainFileError(
            path, f"{mid:.0%} of its pixels are mid-gray; an occupancy map is black (obstacle) and white (free)"
        )
    if min(gray.shape) < cell_px:
        raise TerrainFileError(path, f"is {gray.shape[0]}x{gray.shape[1]} px, smaller than one {cell_px}x{cell_px}-pixel cell")
    blocked_px = _crop(gray < threshold, cell_px)
    h, w = blocked_px.shape[0] // cell_px, blocked_px.shape[1] // cell_px
    blocked = blocked_px.reshape(h, cell_px, w, cell_px).any(axis=(1, 3))
    if blocked.all():
        raise TerrainFileError(path, "has no free cell (everything is black)")
    spec = {"loader": "occupancy", **_file_record(path), "threshold": threshold, "cropped_px": [int(s) for s in blocked_px.shape]}
    return Terrain(np.where(blocked, np.inf, 1.0), blocked_px.astype(np.float32)[None], cell_px=cell_px, spec=spec)


def _hillshaded(dem: np.ndarray, mpp: float, azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """A stand-in orbital image of a DEM: Lambert shading (no cast shadows, so large DTMs stay quick), 8-bit."""
    filled = np.where(np.isfinite(dem), dem, np.nanmedian(dem))
    shade = imagery.hillshade(filled, mpp, azimuth_deg, elevation_deg, ambient=HILLSHADE_AMBIENT, shadows=False)
    return imagery.camera_gray(shade, HILLSHADE_AMBIENT, elevation_deg)


def _same_grid_dem(dem_path: Path, meters_per_pixel: float | None, cell_px: int) -> tuple[np.ndarray, float]:
    """A DEM used on its own pixel grid, with its pixel size; it must hold 2 x 2 cells."""
    dem, mpp = read_dem(dem_path, meters_per_pixel)
    if min(dem.shape) < 2 * cell_px:
        raise TerrainFileError(dem_path, f"is {dem.shape[0]}x{dem.shape[1]} px, too small for 2x2 cells of {cell_px} px")
    return dem, mpp


def load_orbital(
    image_path: str | Path | None,
    dem_path: str | Path,
    *,
    meters_per_pixel: float | None = None,
    cell_px: int = 4,
    max_slope_deg: float = slope_rule.DEFAULT_MAX_SLOPE_DEG,
    slope_cost: float = slope_rule.DEFAULT_SLOPE_COST,
    canny_thresholds: tuple[float, float] = imagery.DEFAULT_CANNY_THRESHOLDS,
    canny_blur_px: float = imagery.DEFAULT_CANNY_BLUR_PX,
    sun_azimuth_deg: float = 315.0,
    sun_elevation_deg: float = 45.0,
) -> Terrain:
    """An orbital image and a DEM of the same ground as a Terrain (channels gray, edges).

    Costs follow the slope rule of ``mars-synth-v1``; pixels without an
    elevation make their cell an obstacle.  When both files are
    georeferenced (GeoTIFF, PDS), they are co-registered through their
    georeferencing (:mod:`terrain.georef`: one CRS, resampled onto the whole
    cells of their overlap, recorded in ``spec["georef"]``), and
    ``meters_per_pixel`` chooses the pixel size of that grid (default: the
    image's).  Otherwise they must share one pixel grid (the same size), and
    ``meters_per_pixel`` supplies or overrides the DEM's pixel size.  With
    ``image_path=None`` the DEM is hillshaded under the given sun instead.
    """
    cell_px = positive_integer(cell_px, "cell_px")
    dem_path = existing_file(dem_path)
    if image_path is None:
        dem, mpp = _same_grid_dem(dem_path, meters_per_pixel, cell_px)
        gray = _hillshaded(dem, mpp, sun_azimuth_deg, sun_elevation_deg)
        records: dict = {"hillshade": {"azimuth_deg": sun_azimuth_deg, "elevation_deg": sun_elevation_deg}}
    else:
        image_path = existing_file(image_path)
        gray, scaling = read_gray(image_path)
        records = {"image": {**_file_record(image_path), "scaling": scaling}}
        if _is_georeferenced(image_path) and _is_georeferenced(dem_path):
            dem = _read_elevations(dem_path)[0]
            given = _given_pixel_size(dem_path, meters_per_pixel)
            gray, dem, mpp, records["georef"] = coregister(image_path, gray, dem_path, dem, given, cell_px, MAX_PIXELS)
        else:
            dem, mpp = _same_grid_dem(dem_path, meters_per_pixel, cell_px)
            if gray.shape != dem.shape:
                unplaced = image_path if not _is_georeferenced(image_path) else dem_path
                raise TerrainFileError(
                    image_path,
                    f"is {gray.shape[0]}x{gray.shape[1]} px but the DEM {dem_path.name} is {dem.shape[0]}x{dem.shape[1]}; "
                    f"they must be co-registered: on the same pixel grid, or both georeferenced ({unplaced.name} "
                    "carries no georeferencing; a GeoTIFF with a transform does)",
                )
    dem, gray = _crop(dem, cell_px), _crop(gray, cell_px)
    cost, _ = slope_rule.slope_cost(dem, mpp, cell_px, max_slope_deg, slope_cost)
    if not np.isfinite(cost).any():
        raise TerrainFileError(
            dem_path, f"has no cell with slope below {max_slope_deg:g} degrees; check meters_per_pixel ({mpp:g})"
        )
    edges = imagery.canny_edges(gray, canny_thresholds[0], canny_thresholds[1], canny_blur_px)
    spec = {
        "loader": "orbital",
        "dem": {**_file_record(dem_path), "nodata_fraction": float(np.mean(np.isnan(dem)))},
        **records,
        "meters_per_pixel": mpp,
        "cropped_px": [int(s) for s in dem.shape],
        "channels": ["gray", "edges"],
        "slope_rule": {"max_slope_deg": max_slope_deg, "slope_cost": slope_cost},
        "canny": {"thresholds": list(canny_thresholds), "blur_px": canny_blur_px},
    }
    return Terrain(cost, np.stack([gray, edges]).astype(np.float32), cell_px=cell_px, meters_per_cell=mpp * cell_px, spec=spec)
