"""The report's overview of a site suite: the stored paths of every tile, in site coordinates, over the whole site.

A site suite stores each tile's costs, gray channel and first rovers' paths
(:func:`compare.execution.runner.figure_maps`) and its place in the site (``cell_offset``,
row and column in cells, in the tile's spec), so the overview is assembled
from the store.  Only the colour is not stored: it is read again from the
site's files (``compare report --site DIR``, else the directory the run's
``--suite`` named, from the current directory), checked against the sha256
the run recorded and resampled onto the site's grid as the gray was
(:func:`terrain.georef.colour_on_grid`).  Without them the overview falls
back to the stored gray and says why.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compare.execution.runner import SAMPLE_ROVERS
from compare.presentation.figures import path_xy
from compare.results.store import Store
from compare.results.summary import Summary
from terrain import TerrainFileError, georef
from terrain.grid import file_sha256
from terrain.loaders import MAX_PIXELS


@dataclass(frozen=True)
class SitePath:
    """One stored path in site pixels: x east, y south of the site's north-west corner."""

    label: str
    xy: np.ndarray
    solved: bool


@dataclass(frozen=True)
class SiteOverview:
    """Everything the overview figure draws, on the site's pixel grid (the tiles' area)."""

    site_id: str
    pixels: np.ndarray  # (H, W, 3) colour, or (H, W) gray with NaN where no tile is stored
    cost: np.ndarray  # (H, W) / cell_px cells, NaN where no tile is stored
    cell_px: int
    meters_per_pixel: float
    tile_cells: int
    background: str  # what the pixels are, for the title
    paths: list[SitePath]
    starts: np.ndarray  # (n, 2) site pixels
    goals: np.ndarray
    k: int
    rovers_drawn: int  # the first rovers of each goal, whose paths a run stores
    tiles_drawn: int
    tiles: int


def site_pixels(kind: str, points: np.ndarray, cell_offset: tuple[int, int], cell_px: int) -> np.ndarray:
    """(x, y) site pixels of a tile's path or cells: a cell at its centre, the tile at ``cell_offset`` (row, col) cells."""
    return (path_xy(kind, np.asarray(points)) + (cell_offset[1], cell_offset[0])) * cell_px


def _suite_argument(command: str) -> str | None:
    try:
        words = shlex.split(command)
    except ValueError:
        return None
    return next((value for option, value in zip(words, words[1:]) if option == "--suite"), None)


def site_directory(store: Store, given: Path | None) -> Path | None:
    """Where the site's files should be: ``given``, else the ``--suite`` directory of the latest invocation naming one here."""
    if given is not None:
        return given
    for invocation in reversed(store.invocations()):
        named = _suite_argument(invocation["command"])
        if named and Path(named).is_dir():
            return Path(named)
    return None


def read_colour(directory: Path, record: dict) -> np.ndarray:
    """The site's colour pixels on its grid, from its files in ``directory``, refused unless they are the run's files."""
    site = record["site"]
    paths = {role: directory / site[role] for role in ("image", "dem")}
    for role, path in paths.items():
        if not path.is_file():
            raise TerrainFileError(path, "not found")
        if file_sha256(path) != record["sha256"][role]:
            raise TerrainFileError(path, "is not the file the run used (its sha256 differs)")
    return georef.colour_on_grid(paths["image"], paths["dem"], float(site["meters_per_pixel"]), site["cell_px"], MAX_PIXELS)


def _background(store: Store, record: dict, georeferenced: bool, given: Path | None, gray: np.ndarray) -> tuple[np.ndarray, str]:
    """The colour image cut to the tiles' area, or the stored gray and why the colour is not there."""
    directory = site_directory(store, given)
    if directory is None:
        return gray, "the stored gray channel (the site's files were not found: compare report --site DIR reads them)"
    if not georeferenced:
        return gray, "the stored gray channel (colour needs a georeferenced image and DEM)"
    try:
        colour = read_colour(directory, record)
    except (TerrainFileError, OSError, ValueError) as error:
        return gray, f"the stored gray channel ({error})"
    h, w = gray.shape
    if colour.shape[0] < h or colour.shape[1] < w:
        return gray, f"the stored gray channel (the colour grid of {directory} is smaller than the run's site)"
    return colour[:h, :w], f"the colour image {record['site']['image']}"


def _mosaic(store: Store, maps: list[dict], shape: tuple[int, int], tile: int, cell_px: int) -> tuple[np.ndarray, np.ndarray]:
    """(gray, cost) of the site assembled from the stored tiles; NaN where a tile kept no arrays."""
    gray = np.full((shape[0] * cell_px, shape[1] * cell_px), np.nan)
    cost = np.full(shape, np.nan)
    for m in maps:
        arrays = store.map_arrays(m["map_index"])
        r0, c0 = m["spec"]["cell_offset"]
        if "cost" in arrays:
            cost[r0 : r0 + tile, c0 : c0 + tile] = arrays["cost"]
        if "image" in arrays:
            gray[r0 * cell_px : (r0 + tile) * cell_px, c0 * cell_px : (c0 + tile) * cell_px] = arrays["image"]
    return gray, cost


def _paths(store: Store, maps: list[dict], k: int, cell_px: int) -> tuple[list[SitePath], np.ndarray, np.ndarray, int]:
    """The stored paths of K = ``k`` in site pixels, the starts and goals they belong to, and how many tiles have any."""
    rows = store.query_rows()
    solved = {
        (str(label), int(m), int(g), int(r))
        for label, kk, m, g, r, ok in zip(rows["label"], rows["k"], rows["map_index"], rows["goal_index"], rows["rover_index"], rows["success"])
        if kk == k and ok == 1
    }  # fmt: skip
    paths, starts, goals, tiles = [], [], [], 0
    for m in maps:
        index, offset = m["map_index"], m["spec"]["cell_offset"]
        drawn = False
        for g, goal in enumerate(store.queries(index)):
            stored = {label: rovers for (label, kk), rovers in store.sample_paths(index, g).items() if kk == k}
            for label, rovers in stored.items():
                for rover, (kind, points) in sorted(rovers.items()):
                    paths.append(SitePath(label, site_pixels(kind, points, offset, cell_px), (label, index, g, rover) in solved))
            if stored:
                starts.append(site_pixels("cells", goal.starts[: min(k, SAMPLE_ROVERS)], offset, cell_px))
                goals.append(site_pixels("cells", np.array([goal.goal]), offset, cell_px))
                drawn = True
        tiles += drawn
    return paths, np.concatenate(starts or [np.empty((0, 2))]), np.concatenate(goals or [np.empty((0, 2))]), tiles


def overview(store: Store, summary: Summary, site: Path | None = None) -> SiteOverview | None:
    """The overview of a site suite's run (``site``: where its files are), or None for other suites."""
    record = summary.experiment.suite
    if record.get("source") != "site" or not summary.ks:
        return None
    params = record["site"]
    tile, cell_px = params["tile_cells"], params["cell_px"]
    grid = record["tiles"]
    maps = [m for m in store.maps() if "cell_offset" in m["spec"]]
    gray, cost = _mosaic(store, maps, (grid[0] * tile, grid[1] * tile), tile, cell_px)
    georeferenced = all("georef" in m["spec"] for m in maps)
    pixels, background = _background(store, record, georeferenced, site, gray)
    k = max(summary.ks)
    paths, starts, goals, tiles = _paths(store, maps, k, cell_px)
    return SiteOverview(
        record["id"], pixels, cost, cell_px, float(params["meters_per_pixel"]), tile, background, paths, starts, goals,
        k, min(k, SAMPLE_ROVERS), tiles, grid[0] * grid[1],
    )  # fmt: skip
