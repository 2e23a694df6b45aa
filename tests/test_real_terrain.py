"""Real orbital products: compressed and colour GeoTIFFs, co-registration through georeferencing, the Gale site suite."""

from __future__ import annotations

import json
import shutil
import sqlite3
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
import tifffile
from cli_checks import fails_with_one_line
from click.testing import CliRunner
from rasterio.transform import Affine

from compare.cli.main import cli
from compare.presentation.site_overview import SiteOverview, overview, site_pixels
from compare.results.store import Store
from compare.results.summary import summarize
from compare.suites.registry import get_suite
from terrain import TerrainFileError, georef, load_orbital
from terrain.loaders import LUMA_WEIGHTS, read_dem, read_gray

GALE = Path(__file__).parent / "data" / "gale"
#: The Gale products' CRS: Mars 2000 sphere, equidistant cylindrical, metres.
MARS_EQC = "+proj=eqc +lat_ts=0 +lat_0=0 +lon_0=0 +x_0=0 +y_0=0 +R=3396190 +units=m +no_defs"


def write_geotiff(path: Path, bands: np.ndarray, transform: Affine, crs: str = MARS_EQC, **profile: object) -> Path:
    bands = bands[None] if bands.ndim == 2 else bands
    with rasterio.open(path, "w", driver="GTiff", width=bands.shape[2], height=bands.shape[1], count=bands.shape[0],
                       dtype=bands.dtype, crs=crs, transform=transform, **profile) as out:  # fmt: skip
        out.write(bands)
    return path


def centres(transform: Affine, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """x (cols) and y (rows) of the pixel centres of a north-up grid."""
    return transform.c + (np.arange(shape[1]) + 0.5) * transform.a, transform.f + (np.arange(shape[0]) + 0.5) * transform.e


# An analytic site: a tilted plane (bilinear interpolation reproduces it exactly) and a brightness ramp.
DEM_AT = Affine(1.0, 0.0, 1000.0, 0.0, -1.0, 2000.0)  # 1 m pixels
IMAGE_AT = Affine(0.7, 0.0, 1003.3, 0.0, -0.7, 1996.1)  # 0.7 m pixels, offset by a fraction of a pixel


def plane(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 2.0 + 0.04 * (x - 1000.0)[None, :] - 0.03 * (y - 2000.0)[:, None]


def ramp(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 20.0 + 2.0 * (x - 1000.0)[None, :] + 1.0 * (2000.0 - y)[:, None]


@pytest.fixture()
def analytic(tmp_path: Path) -> tuple[Path, Path]:
    dem = plane(*centres(DEM_AT, (50, 70))).astype(np.float32)
    dem[20, 30] = -9999.0
    image = np.rint(ramp(*centres(IMAGE_AT, (60, 90)))).astype(np.uint8)
    return (write_geotiff(tmp_path / "ortho.tif", image, IMAGE_AT, compress="deflate"),
            write_geotiff(tmp_path / "dem.tif", dem, DEM_AT, nodata=-9999.0, compress="lzw", predictor=3))  # fmt: skip


def box_average(values: np.ndarray, source: Affine, target: Affine, shape: tuple[int, int]) -> np.ndarray:
    """The area-weighted mean of a piecewise-constant raster over each target pixel (north-up grids)."""

    def weights(start: float, step: float, n_target: int, src_start: float, src_step: float, n_src: int) -> np.ndarray:
        lo = start + np.arange(n_target)[:, None] * step
        src_lo = src_start + np.arange(n_src)[None, :] * src_step
        return np.clip(np.minimum(lo + step, src_lo + src_step) - np.maximum(lo, src_lo), 0.0, None)

    wx = weights(target.c, target.a, shape[1], source.c, source.a, values.shape[1])
    wy = weights(-target.f, -target.e, shape[0], -source.f, -source.e, values.shape[0])  # northing flipped to grow south
    return (wy @ values @ wx.T) / (wy.sum(axis=1)[:, None] * wx.sum(axis=1)[None, :])


# ------------------------------------------------------------------ reading real products


@pytest.mark.parametrize(("compress", "predictor"), [("lzw", 1), ("lzw", 3), ("deflate", 2), ("deflate", 3), ("packbits", 1)])
def test_compressed_geotiff_dems_read_back_equal(tmp_path: Path, compress: str, predictor: int) -> None:
    dem = np.random.default_rng(3).normal(-4450.0, 5.0, (40, 52)).astype(np.float32)
    path = write_geotiff(tmp_path / "dem.tif", dem, DEM_AT, compress=compress, predictor=predictor, nodata=-32767.0)
    values, mpp = read_dem(path)
    assert mpp == 1.0 and np.array_equal(values, dem.astype(np.float64))


def test_a_codec_tifffile_lacks_without_rasterio_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    lzw = write_geotiff(tmp_path / "ctx.tif", np.zeros((8, 8), np.float32), DEM_AT, compress="lzw", predictor=3)
    deflate = write_geotiff(tmp_path / "plain.tif", np.ones((8, 8), np.float32), DEM_AT, compress="deflate")
    monkeypatch.setitem(sys.modules, "rasterio", None)  # import rasterio -> ImportError
    with pytest.raises(TerrainFileError, match=r"ctx.tif: is LZW-compressed and uses the FLOATINGPOINT predictor; "
                                               r"decoding it needs rasterio: pip install 'roverbench\[geo\]'"):  # fmt: skip
        read_dem(lzw)
    assert np.array_equal(read_dem(deflate)[0], np.ones((8, 8)))  # tifffile alone decodes DEFLATE


@pytest.mark.parametrize("layout", ["png", "tiff-contig", "geotiff-planar", "rgba-png"])
def test_colour_images_become_bt601_luma(tmp_path: Path, layout: str) -> None:
    rgb = np.random.default_rng(5).integers(0, 256, (24, 30, 3), dtype=np.uint8)
    path = tmp_path / ("image.png" if "png" in layout else "image.tif")
    if layout == "png":
        cv2.imwrite(str(path), rgb[..., ::-1])  # OpenCV writes BGR
    elif layout == "rgba-png":
        cv2.imwrite(str(path), np.dstack([rgb[..., ::-1], np.full((24, 30), 7, np.uint8)]))
    elif layout == "tiff-contig":
        tifffile.imwrite(path, rgb, photometric="rgb")
    else:
        write_geotiff(path, np.moveaxis(rgb, -1, 0), IMAGE_AT, interleave="band", compress="deflate")
    r, g, b = (rgb[..., i].astype(np.float64) for i in range(3))
    expected = np.rint(0.299 * r + 0.587 * g + 0.114 * b) / 255.0  # BT.601, written out independently of LUMA_WEIGHTS
    gray, scaling = read_gray(path)
    assert LUMA_WEIGHTS == (0.299, 0.587, 0.114)
    assert np.array_equal(gray, expected) and scaling.startswith("BT.601 luma of RGB")


# ------------------------------------------------------------------ co-registration


def test_coregistration_resamples_both_files_onto_the_overlap_against_the_analytic_truth(analytic: tuple[Path, Path]) -> None:
    image, dem = analytic
    gray, heights, mpp, record = georef.coregister(
        image, read_gray(image)[0], dem, read_dem(dem)[0], meters_per_pixel=0.5, cell_px=4, max_pixels=10**8
    )
    # overlap: x 1003.3 .. 1066.3, y 1954.1 .. 1996.1 -> 31 x 21 cells of 2 m from the north-west corner
    grid = Affine(0.5, 0.0, 1003.3, 0.0, -0.5, 1996.1)
    assert mpp == 0.5 and heights.shape == gray.shape == (84, 124) and record["shape_cells"] == [21, 31]
    assert record["pixel_transform"] == pytest.approx(list(grid)[:6]) and record["cell_transform"] == pytest.approx(
        [2, 0, 1003.3, 0, -2, 1996.1]
    )
    assert record["bounds"] == pytest.approx([1003.3, 1954.1, 1065.3, 1996.1])
    x, y = centres(grid, heights.shape)
    # the DEM: bilinear reproduces the plane wherever no no-data pixel is within one DEM pixel
    near_hole = (np.abs(y - 1979.5) < 1.0)[:, None] & (np.abs(x - 1030.5) < 1.0)[None, :]
    assert np.array_equal(np.isnan(heights), near_hole)
    assert np.abs(heights - plane(x, y))[~near_hole].max() < 1e-5
    # the image: the area-weighted mean of the source pixels each pixel covers, requantised to 8 bits
    source = np.rint(ramp(*centres(IMAGE_AT, (60, 90))))
    assert np.abs(gray * 255 - box_average(source, IMAGE_AT, grid, gray.shape)).max() <= 0.5 + 1e-6
    error = gray * 255 - ramp(x, y)  # and so, within the sources' pixel size, the continuous ramp
    assert abs(error.mean()) < 0.1 and np.abs(error).max() < 2.0


def test_a_shifted_footprint_is_cropped_to_the_overlap(tmp_path: Path) -> None:
    dem = plane(*centres(DEM_AT, (50, 70))).astype(np.float32)
    picture = np.random.default_rng(8).integers(10, 250, (50, 70)).astype(np.uint8)
    shifted = Affine(1.0, 0.0, 1007.0, 0.0, -1.0, 1996.0)  # 7 px east, 4 px south of the DEM
    image_path = write_geotiff(tmp_path / "img.tif", picture, shifted)
    dem_path = write_geotiff(tmp_path / "dem.tif", dem, DEM_AT)
    world = load_orbital(image_path, dem_path, cell_px=2, max_slope_deg=30.0)
    placed = world.spec["georef"]
    assert world.shape == (23, 31) and placed["bounds"] == pytest.approx([1007.0, 1950.0, 1069.0, 1996.0])
    own_pixels = (picture[:46, :62] / 255.0).astype(np.float32)  # the image's own pixels, no resampling blur
    assert np.array_equal(world.image[0], own_pixels)
    gray, heights, _, _ = georef.coregister(image_path, picture / 255.0, dem_path, dem.astype(np.float64), None, 2, 10**8)
    assert np.array_equal(heights, dem[4:50, 7:69].astype(np.float64))


def test_pixels_beyond_the_dems_outer_pixel_centres_have_no_height(tmp_path: Path) -> None:
    narrow = Affine(1.0, 0.0, 1005.0, 0.0, -1.0, 2000.0)  # the DEM's west edge lies inside the image
    dem_path = write_geotiff(tmp_path / "dem.tif", plane(*centres(narrow, (50, 70))).astype(np.float32), narrow)
    image = np.rint(ramp(*centres(IMAGE_AT, (60, 90)))).astype(np.uint8)
    world = load_orbital(write_geotiff(tmp_path / "img.tif", image, IMAGE_AT), dem_path, meters_per_pixel=0.5, max_slope_deg=30.0)
    assert world.spec["georef"]["bounds"][0] == 1005.0
    assert not world.free[:, 0].any() and world.free[:, 1:].all()  # the westmost pixels extrapolate: their cells are obstacles
    assert world.spec["dem"]["nodata_fraction"] == pytest.approx(1 / world.image.shape[2])


def test_identical_grids_are_used_as_they_are(tmp_path: Path) -> None:
    dem = plane(*centres(DEM_AT, (48, 64))).astype(np.float32)
    picture = np.random.default_rng(2).integers(0, 256, (48, 64)).astype(np.uint8)
    world = load_orbital(
        write_geotiff(tmp_path / "i.tif", picture, DEM_AT), write_geotiff(tmp_path / "d.tif", dem, DEM_AT), max_slope_deg=30.0
    )
    assert np.array_equal(world.image[0], (picture / 255.0).astype(np.float32)) and world.spec["georef"]["shape_px"] == [48, 64]


def test_bad_pairs_say_what_is_wrong_in_one_line(
    tmp_path: Path, analytic: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    image, dem = analytic
    far = write_geotiff(
        tmp_path / "far.tif", np.full((20, 20), 9, np.uint8) + np.eye(20, dtype=np.uint8), Affine(1, 0, 5000, 0, -1, 2000)
    )
    other_crs = write_geotiff(
        tmp_path / "other.tif", np.eye(20, dtype=np.uint8), IMAGE_AT, crs=MARS_EQC.replace("+lon_0=0", "+lon_0=137")
    )
    degrees = write_geotiff(
        tmp_path / "deg.tif", np.eye(20, dtype=np.uint8), Affine(1e-4, 0, 137.3, 0, -1e-4, -4.6), crs="EPSG:4326"
    )
    rotated = write_geotiff(tmp_path / "rot.tif", np.eye(20, dtype=np.uint8), Affine(0.7, 0.1, 1003.3, 0.1, -0.7, 1996.1))
    png = tmp_path / "ortho.png"
    cv2.imwrite(str(png), np.eye(30, dtype=np.uint8) * 200)
    cases = [
        (
            far,
            r"far.tif: does not overlap the DEM dem.tif: the image covers x 5000.0..5020.0, y 1980.0..2000.0, the DEM x 1000.0",
        ),
        (other_crs, r"other.tif: is in CRS .*lon_0=137.* but the DEM dem.tif is in .*lon_0=0.*; reproject one"),
        (degrees, r"deg.tif: is in a geographic CRS \(degrees\); reproject it to a metric projection"),
        (rotated, r"rot.tif: is not a north-up grid"),
        (png, r"ortho.png: is 30x30 px but the DEM dem.tif is 50x70; .* \(ortho.png carries no georeferencing"),
    ]
    for path, message in cases:
        with pytest.raises(TerrainFileError, match=message) as caught:
            load_orbital(path, dem)
        assert "\n" not in str(caught.value)
    with pytest.raises(TerrainFileError, match="less than 2x2 cells of 64 m"):
        load_orbital(image, dem, meters_per_pixel=16.0)
    monkeypatch.setitem(sys.modules, "rasterio", None)
    with pytest.raises(TerrainFileError, match=r"co-registering an image and a DEM through their georeferencing needs rasterio"):
        load_orbital(
            write_geotiff(tmp_path / "d.tif", np.eye(8, dtype=np.uint8), IMAGE_AT),
            write_geotiff(tmp_path / "e.tif", np.zeros((8, 8), np.float32), DEM_AT),
        )


# ------------------------------------------------------------------ the shipped Gale crop and its suite


def test_the_gale_crop_loads_with_its_crs_and_transforms() -> None:
    world = load_orbital(
        GALE / "gale_hirise_ortho_crop.tif", GALE / "gale_dem_1m_crop.tif", meters_per_pixel=0.5, max_slope_deg=10.0
    )
    placed = world.spec["georef"]
    assert placed["crs"].startswith('PROJCS["Mars2000 Equidistant Cylindrical clon0"')
    west, north = 8142520.039648757, -276578.7604332356  # the image crop's north-west corner: the DEM covers more
    assert placed["pixel_transform"] == pytest.approx([0.5, 0.0, west, 0.0, -0.5, north])
    assert placed["cell_transform"] == pytest.approx([2.0, 0.0, west, 0.0, -2.0, north])
    assert placed["dem"] == {"transform": [1.0, 0.0, 8142514.0, 0.0, -1.0, -276574.0], "shape": [80, 150]}
    assert placed["image"]["shape"] == [114, 220] and placed["image"]["transform"][0] == pytest.approx(0.63595, abs=1e-5)
    assert (
        world.shape == (36, 69)
        and world.meters_per_cell == 2.0
        and world.spec["image"]["scaling"] == "BT.601 luma of RGB, uint8/255"
    )
    assert 0.3 < float(np.mean(~world.free)) < 0.5  # slopes over 10 degrees at the dunes' edge
    json.dumps(world.spec)  # JSON all the way down
    with rasterio.open(GALE / "gale_dem_1m_crop.tif") as source:  # LZW + floating-point predictor, as USGS ships DEMs
        assert source.compression.name == "lzw"
        assert np.array_equal(read_dem(GALE / "gale_dem_1m_crop.tif")[0], source.read(1).astype(np.float64))


def test_the_gale_site_suite_cuts_tiles_at_the_papers_scale() -> None:
    suite = get_suite(str(GALE))
    assert suite.id == "gale-crop-v1" and suite.max_maps == 2 and suite.default_map_mode == "oracle"
    tile = suite.terrain(1, seed=0)
    assert tile.shape == (32, 32) and tile.image.shape == (2, 128, 128) and tile.cell_px == 4
    assert np.array_equal(tile.cost, suite.site.cost[:32, 32:64])
    assert tile.spec["georef"]["cell_transform"] == pytest.approx(
        [2.0, 0.0, 8142520.039648757 + 64.0, 0.0, -2.0, -276578.7604332356]
    )
    assert tile.spec["params"]["max_slope_deg"] == 10.0
    first, again = suite.queries(1, tile, 3, 4), suite.queries(1, tile, 3, 4)
    assert all(np.array_equal(a.starts, b.starts) for a, b in zip(first, again))


#: The Gale crop's site in tiles of 32 cells: 36 x 69 cells make one row of two tiles.
CROP_TILES_WIDE, TILE_CELLS = 69 // 32, 32


@pytest.fixture(scope="module")
def gale_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One run of a classical and a learned planner on both tiles of the Gale crop, shared by the tests below."""
    out = tmp_path_factory.mktemp("gale") / "run"
    options = "--planners astar,dbcnn --maps 2 --rovers 2 --workers 1".split()
    result = CliRunner().invoke(cli, ["run", *options, "--suite", str(GALE), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_compare_run_on_the_gale_crop_stores_every_task(gale_run: Path) -> None:
    with sqlite3.connect(gale_run / "results.sqlite") as db:
        assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2 * 2 * 2  # planners x tiles x goals
        specs = [json.loads(spec) for (spec,) in db.execute("SELECT spec_json FROM maps ORDER BY map_index")]
        # every tile, not only the first three maps, keeps what the site overview draws
        assert db.execute("SELECT COUNT(DISTINCT map_index) FROM map_arrays").fetchone()[0] == 2
        with_paths = "SELECT COUNT(DISTINCT r.map_index) FROM paths s JOIN runs r ON r.id = s.run_id"
        assert db.execute(with_paths).fetchone()[0] == 2
    assert [spec["tile"] for spec in specs] == [[0, 0], [0, 1]] and specs[0]["georef"]["crs"].startswith("PROJCS")


def test_each_tile_records_its_cell_offset_in_the_site(gale_run: Path) -> None:
    with sqlite3.connect(gale_run / "results.sqlite") as db:
        offsets = [json.loads(spec)["cell_offset"] for (spec,) in db.execute("SELECT spec_json FROM maps ORDER BY map_index")]
    expected = [[index // CROP_TILES_WIDE * TILE_CELLS, index % CROP_TILES_WIDE * TILE_CELLS] for index in range(2)]
    assert offsets == expected == [[0, 0], [0, 32]]


def test_site_pixels_puts_a_tiles_path_on_the_site() -> None:
    # cell (row 3, col 5) of the tile at (0, 32) cells: its centre is site cell (3.5, 37.5), 4 pixels a cell
    assert site_pixels("cells", np.array([[3, 5]]), (0, 32), 4).tolist() == [[150.0, 14.0]]
    # waypoints are (x, y) in the tile's cells already
    assert site_pixels("waypoints", np.array([[5.5, 3.5]]), (32, 0), 4).tolist() == [[22.0, 142.0]]


def _overview(run: Path, site: Path | None = None) -> SiteOverview:
    store = Store.open_existing(run)
    try:
        found = overview(store, summarize(store, None, save=False), site)
    finally:
        store.close()
    assert found is not None
    return found


def test_the_overview_draws_stored_paths_on_the_sites_cells_over_its_colour(gale_run: Path) -> None:
    found = _overview(gale_run)
    site = get_suite(str(GALE)).site
    assert found.background == "the colour image gale_hirise_ortho_crop.tif" and found.tiles_drawn == found.tiles == 2
    assert len(found.paths) == 2 * 2 * 2 * 2  # planners x tiles x goals x rovers (K = 2 < the 8 a run stores)
    for path in found.paths:  # every cell of a classical path lies on a free cell of the site, off by nothing
        if path.label == "astar":
            rows, cols = (path.xy[:, 1] / 4).astype(int), (path.xy[:, 0] / 4).astype(int)
            assert np.isfinite(site.cost[rows, cols]).all() and (path.xy % 4 == 2).all()
    assert np.array_equal(np.isinf(found.cost), np.isinf(site.cost[:32, :64]))
    # the colour lies on the planners' pixel grid: its BT.601 luma is the stored gray, up to 8-bit rounding
    assert found.pixels.shape == (128, 256, 3)
    assert np.abs(found.pixels @ np.array(LUMA_WEIGHTS) - site.image[0, :128, :256]).max() < 2.5 / 255


def test_the_overview_falls_back_to_the_stored_gray_and_says_why(gale_run: Path, tmp_path: Path) -> None:
    missing = _overview(gale_run, tmp_path / "nowhere")
    assert missing.pixels.shape == (128, 256) and "stored gray channel" in missing.background
    assert "gale_hirise_ortho_crop.tif: not found" in missing.background
    assert np.array_equal(missing.pixels, get_suite(str(GALE)).site.image[0, :128, :256].astype(np.float64))
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(GALE / "gale_dem_1m_crop.tif", other / "gale_hirise_ortho_crop.tif")  # right name, other bytes
    shutil.copy(GALE / "gale_dem_1m_crop.tif", other)
    assert "sha256 differs" in _overview(gale_run, other).background


def test_compare_report_of_a_site_writes_the_overview(gale_run: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["report", str(gale_run), "--to", str(tmp_path), "--site", str(tmp_path / "nowhere")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "figures" / "site_paths.png").stat().st_size > 10_000
    caption = next(line for line in (tmp_path / "report.md").read_text().splitlines() if "figures/site_paths.png" in line)
    assert "gale-crop-v1: 16 paths of astar, dbcnn on 2 of 2 tiles" in caption and "stored gray channel" in caption
    assert "gale-crop-v1: 16 paths of astar, dbcnn" in (tmp_path / "report.html").read_text()  # the page has it too


def test_bad_site_directories_exit_2_with_one_line(tmp_path: Path, analytic: tuple[Path, Path]) -> None:
    manifest = json.loads((GALE / "site.json").read_text())
    site = tmp_path / "site"
    site.mkdir()
    (site / "site.json").write_text(json.dumps({**manifest, "tile_cells": "32"}))
    fails_with_one_line(
        ["run", "--suite", str(site), "--out", str(tmp_path / "x")], "site.json: field 'tile_cells' must be an integer"
    )
    for checksum in (5, None):
        (site / "site.json").write_text(json.dumps({**manifest, "sha256": {"image": checksum}}))
        fails_with_one_line(["run", "--suite", str(site), "--out", str(tmp_path / "x")], "field 'sha256' must map")
    far = write_geotiff(site / "far.tif", np.eye(20, dtype=np.uint8) * 99, Affine(1, 0, 5000, 0, -1, 2000))
    (site / "site.json").write_text(json.dumps({**manifest, "image": far.name, "dem": str(analytic[1])}))
    fails_with_one_line(["run", "--suite", str(site), "--out", str(tmp_path / "x")], "far.tif: does not overlap the DEM dem.tif")
    (site / "site.json").write_text(
        json.dumps({**manifest, "image": str(analytic[0]), "dem": str(analytic[1]), "tile_cells": 64})
    )
    fails_with_one_line(["run", "--suite", str(site), "--out", str(tmp_path / "x")], "21x31 cells, less than one tile of 64x64")
    impostor = tmp_path / "gale-1m"  # the built-in site's file names, other bytes
    impostor.mkdir()
    shutil.copy(GALE / "gale_hirise_ortho_crop.tif", impostor / "gale_hirise_ortho_z17_mosaic.tif")
    shutil.copy(GALE / "gale_dem_1m_crop.tif", impostor / "missionDEM_gale_1m.tif")
    fails_with_one_line(
        ["run", "--suite", str(impostor), "--out", str(tmp_path / "x")], "is not the file site gale-1m-v1 was defined on"
    )
    assert not (tmp_path / "x").exists()
