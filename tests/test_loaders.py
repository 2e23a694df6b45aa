"""Loaders: occupancy pictures, orbital image + DEM pairs, HiRISE PDS DTMs; good files and each kind of bad one."""

from __future__ import annotations

import logging
import sys
import types
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile

import terrain
from terrain import TerrainFileError, load_occupancy, load_orbital, mars
from terrain.loaders import read_dem
from terrain.slope import slope_cost

PIXEL_SCALE = 33550
GDAL_NODATA = 42113


def write_dem(path, dem, scale=(0.5, 0.5), nodata=None):
    tags = [(PIXEL_SCALE, "d", 3, (scale[0], scale[1], 0.0), False)] if scale else []
    if nodata is not None:
        tags.append((GDAL_NODATA, "s", 0, str(nodata), False))
    tifffile.imwrite(path, dem, extratags=tags)
    return path


@pytest.fixture(scope="module")
def scene():
    return mars.synthesize(np.random.default_rng(21), size=64, max_slope_deg=15.0)


@pytest.fixture()
def pair(tmp_path, scene):
    image = tmp_path / "ortho.png"
    cv2.imwrite(str(image), np.rint(scene.gray * 255).astype(np.uint8))
    dem = write_dem(tmp_path / "dtm.tif", scene.dem.astype(np.float64))
    return image, dem


# ------------------------------------------------------------------ occupancy


def test_occupancy_png_black_is_obstacle(tmp_path):
    picture = np.full((20, 30), 255, np.uint8)
    picture[3:7, 5:12] = 0
    picture[15, 29] = 10
    cv2.imwrite(str(tmp_path / "map.png"), picture)
    world = load_occupancy(tmp_path / "map.png")
    assert world.shape == (20, 30) and world.cell_px == 1
    assert np.array_equal(~world.free, picture < 128)
    assert world.spec["loader"] == "occupancy" and world.spec["file"] == "map.png" and len(world.spec["sha256"]) == 64


def test_occupancy_cells_of_several_pixels_colour_and_16_bit(tmp_path):
    picture = np.full((9, 12), 65535, np.uint16)
    picture[0, 0] = 0
    picture[5, 7] = 0
    cv2.imwrite(str(tmp_path / "deep.png"), picture)
    world = load_occupancy(tmp_path / "deep.png", cell_px=4)
    assert world.shape == (2, 3) and world.image.shape == (1, 8, 12)
    assert world.spec["cropped_px"] == [8, 12]
    assert np.array_equal(~world.free, [[True, False, False], [False, True, False]])
    colour = np.full((6, 6, 3), 255, np.uint8)
    colour[2, 3] = (0, 0, 0)
    cv2.imwrite(str(tmp_path / "rgb.png"), colour)
    assert np.argwhere(~load_occupancy(tmp_path / "rgb.png").free).tolist() == [[2, 3]]


def test_occupancy_bad_files_name_the_file_and_the_problem(tmp_path):
    with pytest.raises(TerrainFileError, match="missing.png: no such file"):
        load_occupancy(tmp_path / "missing.png")
    (tmp_path / "text.png").write_text("not an image")
    with pytest.raises(TerrainFileError, match="text.png: not a readable image"):
        load_occupancy(tmp_path / "text.png")
    cv2.imwrite(str(tmp_path / "black.png"), np.zeros((5, 5), np.uint8))
    with pytest.raises(TerrainFileError, match="black.png: has no free cell"):
        load_occupancy(tmp_path / "black.png")
    photo = np.random.default_rng(0).integers(70, 180, (16, 16)).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), photo)
    with pytest.raises(TerrainFileError, match="photo.png: .*mid-gray"):
        load_occupancy(tmp_path / "photo.png")
    cv2.imwrite(str(tmp_path / "tiny.png"), np.full((2, 2), 255, np.uint8))
    with pytest.raises(TerrainFileError, match="smaller than one"):
        load_occupancy(tmp_path / "tiny.png", cell_px=4)
    with pytest.raises(terrain.TerrainError, match="threshold"):
        load_occupancy(tmp_path / "tiny.png", threshold=1.5)
    with pytest.raises(TerrainFileError, match="not a regular file"):
        load_occupancy(tmp_path)


def test_tiff_occupancy_maps_read_as_displayed_whatever_their_photometric_interpretation(tmp_path):
    """White-is-zero and palette TIFFs store other values than they show; black must still mean obstacle."""
    shown = np.full((8, 8), 255, np.uint8)
    shown[1, 2] = shown[5, 6] = shown[7, 0] = 0
    tifffile.imwrite(tmp_path / "black-is-zero.tif", shown, photometric="minisblack")
    tifffile.imwrite(tmp_path / "white-is-zero.tif", 255 - shown, photometric="miniswhite")
    tifffile.imwrite(tmp_path / "bilevel.tif", shown == 0, photometric="miniswhite")  # 1 bit: True is black
    deep = (shown == 255).astype(np.uint16) * 65535
    tifffile.imwrite(tmp_path / "white-is-zero-16.tif", 65535 - deep, photometric="miniswhite")  # inverted from 65535, not 255
    colours = np.zeros((3, 256), np.uint16)
    colours[:, 1] = 65535  # index 0 black, index 1 white
    tifffile.imwrite(tmp_path / "palette.tif", (shown == 255).astype(np.uint8), photometric="palette", colormap=colours)
    for name in ("black-is-zero", "white-is-zero", "white-is-zero-16", "bilevel", "palette"):
        assert np.array_equal(~load_occupancy(tmp_path / f"{name}.tif").free, shown == 0), name


def test_a_palette_tiff_image_is_its_colours_not_its_indices(tmp_path):
    ramp = np.linspace(0, 65535, 256).astype(np.uint16)
    colours = np.stack([ramp, ramp, ramp])
    shuffled = np.random.default_rng(3).permutation(256)  # index i shows gray level shuffled[i]
    indices = np.argsort(shuffled)[np.arange(256).reshape(16, 16)].astype(np.uint8)
    tifffile.imwrite(tmp_path / "palette.tif", indices, photometric="palette", colormap=colours[:, shuffled])
    gray, scaling = terrain.loaders.read_gray(tmp_path / "palette.tif")
    assert scaling.startswith("BT.601 luma of RGB")
    assert np.corrcoef(gray.ravel(), np.arange(256))[0, 1] > 0.999


def test_damaged_tiffs_are_file_errors_naming_the_file(tmp_path):
    picture = np.random.default_rng(0).integers(0, 255, (64, 64)).astype(np.uint8)
    tifffile.imwrite(tmp_path / "whole.tif", picture, compression="zlib")
    whole = (tmp_path / "whole.tif").read_bytes()
    (tmp_path / "truncated.tif").write_bytes(whole[: len(whole) - 200])
    with pytest.raises(TerrainFileError, match=r"truncated.tif: not a readable TIFF \(error: "):
        terrain.loaders.read_gray(tmp_path / "truncated.tif")
    tifffile.imwrite(tmp_path / "codec.tif", picture)
    with tifffile.TiffFile(tmp_path / "codec.tif") as tif:
        offset = tif.pages[0].tags["Compression"].valueoffset
    damaged = bytearray((tmp_path / "codec.tif").read_bytes())
    damaged[offset : offset + 2] = (512).to_bytes(2, "little")  # a compression code no codec knows
    (tmp_path / "codec.tif").write_bytes(bytes(damaged))
    with pytest.raises(TerrainFileError, match="codec.tif: "):
        terrain.loaders.read_gray(tmp_path / "codec.tif")


def test_a_damaged_tag_tifffile_skips_prints_nothing(tmp_path, caplog):
    """tifffile logs a tag it cannot read as an ERROR and reads on; on the command line that was a stray line."""
    picture = np.random.default_rng(0).integers(0, 255, (16, 16)).astype(np.uint8)
    tifffile.imwrite(tmp_path / "tag.tif", picture, software="roverbench test")
    with tifffile.TiffFile(tmp_path / "tag.tif") as tif:
        entry = tif.pages[0].tags["Software"].offset
    damaged = bytearray((tmp_path / "tag.tif").read_bytes())
    damaged[entry + 2 : entry + 4] = (176).to_bytes(2, "little")  # no TIFF data type has this number
    (tmp_path / "tag.tif").write_bytes(bytes(damaged))
    with caplog.at_level(logging.DEBUG, logger="tifffile"):
        gray, _ = terrain.loaders.read_gray(tmp_path / "tag.tif")
        assert logging.getLogger("tifffile").level == logging.DEBUG  # the caller's level is back
    assert gray.shape == (16, 16) and not [record for record in caplog.records if record.name == "tifffile"]


# ------------------------------------------------------------------- orbital


def test_orbital_pair_reproduces_the_synthetic_scene_through_files(pair, scene):
    image, dem = pair
    world = load_orbital(image, dem, cell_px=4, max_slope_deg=15.0)
    assert world.meters_per_cell == pytest.approx(2.0) and world.spec["meters_per_pixel"] == 0.5
    assert np.array_equal(world.cost, scene.cost)
    assert np.array_equal(world.image[0], scene.gray) and np.array_equal(world.image[1], scene.edges)
    assert world.spec["dem"]["file"] == "dtm.tif" and world.spec["image"]["scaling"] == "uint8/255"


def test_a_gray_picture_saved_as_colour_loads_as_the_same_gray(pair, scene, tmp_path):
    colour = tmp_path / "colour.png"
    cv2.imwrite(str(colour), np.dstack([np.rint(scene.gray * 255).astype(np.uint8)] * 3))
    world = load_orbital(colour, pair[1], cell_px=4, max_slope_deg=15.0)
    assert np.array_equal(world.image[0], scene.gray)
    assert world.spec["image"]["scaling"] == "BT.601 luma of RGB, uint8/255"


def test_orbital_16_bit_tiff_image_float32_dem_and_cropping(tmp_path, scene):
    dem = write_dem(tmp_path / "dem32.tif", scene.dem[:62, :63].astype(np.float32))
    image = tmp_path / "img16.tif"
    tifffile.imwrite(image, (scene.gray[:62, :63] * 4000 + 100).astype(np.uint16))
    world = load_orbital(image, dem, cell_px=4, max_slope_deg=15.0)
    assert world.shape == (15, 15) and world.spec["cropped_px"] == [60, 60]
    gray = world.image[0]
    assert gray.min() == 0.0 and gray.max() == 1.0 and world.spec["image"]["scaling"].startswith("uint16 stretch")
    assert np.corrcoef(gray.ravel(), scene.gray[:60, :60].ravel())[0, 1] > 0.99
    expected, _ = slope_cost(scene.dem[:60, :60].astype(np.float32).astype(np.float64), 0.5, 4, 15.0, 4.0)
    assert np.array_equal(world.cost, expected)


def test_dem_nodata_cells_become_obstacles_and_missing_image_is_hillshaded(tmp_path):
    dem = np.zeros((16, 16), np.float32)
    dem[2, 2] = -3.4028227e38  # HiRISE's no-data marker
    dem[12, 12] = -9999.0
    path = write_dem(tmp_path / "holes.tif", dem, scale=(1.0, 1.0), nodata=-9999)
    world = load_orbital(None, path, cell_px=4)
    blocked = np.argwhere(~world.free).tolist()
    assert [0, 0] in blocked and [3, 3] in blocked and world.free[1:3, 1:3].all()
    assert world.spec["dem"]["nodata_fraction"] == pytest.approx(2 / 256)
    assert "hillshade" in world.spec and world.image.shape == (2, 16, 16)


def test_meters_per_pixel_argument_overrides_and_fills_in(tmp_path, scene):
    bare = write_dem(tmp_path / "bare.tif", scene.dem, scale=None)
    with pytest.raises(TerrainFileError, match="bare.tif: carries no pixel size; pass meters_per_pixel"):
        read_dem(bare)
    dem, mpp = read_dem(bare, meters_per_pixel=0.5)
    assert mpp == 0.5 and np.array_equal(dem, scene.dem)
    with pytest.raises(TerrainFileError, match="meters_per_pixel must be a positive number"):
        read_dem(bare, meters_per_pixel=-2.0)


@pytest.mark.parametrize(
    ("make_dem", "message"),
    [
        (lambda p: write_dem(p, np.full((8, 8), np.nan, np.float32)), "no valid elevation"),
        (lambda p: write_dem(p, np.linspace(0, 1e6, 64).reshape(8, 8)), "relief; not elevations in metres"),
        (lambda p: write_dem(p, np.zeros((8, 8)), scale=(0.5, 1.0)), "non-square pixels"),
        (lambda p: write_dem(p, np.zeros((8, 8)), scale=(1e-5, 1e-5)), "looks like degrees"),
        (lambda p: tifffile.imwrite(p, np.zeros((8, 8, 3), np.float32), photometric="rgb"), "single band"),
        (lambda p: write_dem(p, np.zeros((8, 8), bool)), "holds bool values"),
        (lambda p: p.write_bytes(b"II*\x00garbage that is no TIFF"), "not a readable TIFF"),
    ],
)
def test_bad_dems_are_rejected_naming_the_file(tmp_path, make_dem, message):
    path = tmp_path / "bad.tif"
    make_dem(path)
    with pytest.raises(TerrainFileError, match=f"bad.tif: .*{message}"):
        read_dem(path)


def test_bad_orbital_pairs_are_rejected_naming_the_file(tmp_path, pair, scene):
    image, dem = pair
    small = tmp_path / "small.png"
    small_pixels = np.full((32, 64), 9, np.uint8)
    small_pixels[0, 0] = 200
    cv2.imwrite(str(small), small_pixels)
    with pytest.raises(
        TerrainFileError, match=r"small.png: is 32x64 px but the DEM dtm.tif is 64x64; they must be co-registered"
    ):
        load_orbital(small, dem)
    colour = tmp_path / "colour.tif"
    tifffile.imwrite(colour, np.zeros((64, 64, 5), np.uint8), photometric="minisblack", planarconfig="contig")
    with pytest.raises(TerrainFileError, match="colour.tif: has 5 channels; expected gray, RGB or RGBA"):
        load_orbital(colour, dem)
    flat = tmp_path / "flat.png"
    cv2.imwrite(str(flat), np.full((64, 64), 90, np.uint8))
    with pytest.raises(TerrainFileError, match="flat.png: is a constant image"):
        load_orbital(flat, dem)
    with pytest.raises(TerrainFileError, match=r"ortho.png: unsupported DEM format '.png'"):
        load_orbital(image, image)
    cliff = write_dem(tmp_path / "cliff.tif", np.tile(np.arange(64.0) * 10, (64, 1)))
    with pytest.raises(TerrainFileError, match="cliff.tif: has no cell with slope below"):
        load_orbital(image, cliff)
    with pytest.raises(TerrainFileError, match="too small"):
        load_orbital(None, write_dem(tmp_path / "crumb.tif", np.zeros((6, 6))), cell_px=4)


# ------------------------------------------------------------- PDS via rasterio


def test_pds_img_without_rasterio_says_how_to_install_it(tmp_path, monkeypatch):
    path = tmp_path / "DTEEC_000000_0000_000000_A01.IMG"
    path.write_bytes(b"PDS_VERSION_ID = PDS3\r\nEND\r\n")
    monkeypatch.setitem(sys.modules, "rasterio", None)  # import rasterio -> ImportError
    with pytest.raises(TerrainFileError, match=r"A01.IMG: reading PDS .IMG DTMs needs rasterio: pip install 'roverbench\[geo\]'"):
        load_orbital(None, path)


class _FakeSource:
    """What rasterio.open returns, for a georeferenced 1 m/px DTM with one no-data pixel."""

    def __init__(self, dem):
        self.dem = dem
        self.height, self.width = dem.shape
        self.crs = "EQUIRECTANGULAR MARS"
        self.transform = types.SimpleNamespace(is_identity=False)
        self.res = (1.0, -1.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def read(self, band, masked=False):
        assert band == 1 and masked
        return np.ma.masked_equal(self.dem, -3.4028227e38)


def test_pds_img_is_read_through_rasterio_with_its_pixel_size_and_no_data(tmp_path, monkeypatch):
    dem = np.add.outer(np.arange(16.0), np.arange(16.0)) * 0.05
    dem[5, 9] = -3.4028227e38
    opened = []

    class RasterioIOError(Exception):
        pass

    def fake_open(path):
        opened.append(str(path))
        if str(path).endswith("broken.IMG"):
            raise RasterioIOError("not recognized as a supported file format")
        return _FakeSource(dem.copy())

    errors = types.ModuleType("rasterio.errors")
    errors.RasterioIOError = RasterioIOError
    fake = types.ModuleType("rasterio")
    fake.open = fake_open
    fake.errors = errors
    monkeypatch.setitem(sys.modules, "rasterio", fake)
    monkeypatch.setitem(sys.modules, "rasterio.errors", errors)
    path = tmp_path / "dtm.IMG"
    path.write_bytes(b"stand-in; the fake rasterio supplies the pixels")
    world = load_orbital(None, path, cell_px=4)
    assert opened == [str(path)] and world.meters_per_cell == 4.0 and world.shape == (4, 4)
    assert not world.free[1, 2] and world.free.sum() == 15  # the no-data pixel's cell only
    (tmp_path / "broken.IMG").write_bytes(b"junk")
    with pytest.raises(TerrainFileError, match="broken.IMG: not a readable PDS/GDAL raster"):
        read_dem(tmp_path / "broken.IMG")


def test_a_damaged_dem_beside_a_georeferenced_image_is_a_file_error(tmp_path):
    """A DEM from a fuzz of real ones, whose damaged tag made the georeferencing probe raise a TypeError."""
    damaged = Path(__file__).parent / "data" / "damaged" / "dem-with-a-broken-tag.tif"
    image = tmp_path / "image.tif"
    placement = [(33550, 12, 3, (1.0, 1.0, 0.0), False), (33922, 12, 6, (0, 0, 0, 0, 0, 0), False)]
    tifffile.imwrite(image, np.random.default_rng(0).integers(0, 256, (32, 32)).astype(np.uint8), extratags=placement)
    with pytest.raises(TerrainFileError, match="dem-with-a-broken-tag.tif"):
        load_orbital(image, damaged)

