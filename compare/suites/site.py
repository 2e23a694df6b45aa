"""A real site as a suite: ``compare run --suite SITE_DIR`` on tiles of an orbital image and its DEM.

A site is a directory holding an orbital image and a DEM of the same ground
(georeferenced GeoTIFFs, co-registered by ``terrain.load_orbital``) and a
``site.json`` manifest saying how to cut it into maps; a directory holding the
files of a built-in site (:data:`BUILTIN_SITES`: Gale crater, as in
``../shared/mars-real/gale-1m``) needs no manifest.

The whole site is loaded once onto one grid, at the scale the shipped Mars
weights were trained on (0.5 m pixels, cells of 4 x 4 pixels, 10 degree
slope limit, as ``paper-mars128``), and then cut into square tiles of
``tile_cells`` cells (32 cells = the paper's 128-pixel images), row by row
from the north-west corner; the cells left over at the east and south edges
are not used.  Costs, slopes and edges are computed on the whole site before
it is cut, so a tile's border cells are what they are in the site.  Map i is
tile i; goals and starts are sampled per tile with the seed, as in the
generated suites.  Classical planners get the true costs from the DEM
(``oracle``), learned planners the image channels.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from compare.suites.map_modes import ORACLE
from compare.suites.queries import GoalQueries, QuerySamplingError, Sampling, sample_queries
from terrain import Terrain, TerrainFileError, load_orbital

SITE_MANIFEST = "site.json"
FORMAT = "roverbench-site"
FORMAT_VERSION = 1
#: Keys of a manifest with their types; ``sha256`` (of ``image`` and ``dem``) is optional.
MANIFEST_FIELDS: dict[str, type | tuple[type, ...]] = {
    "format": str,
    "format_version": int,
    "id": str,
    "description": str,
    "image": str,
    "dem": str,
    "meters_per_pixel": (int, float),
    "cell_px": int,
    "tile_cells": int,
    "max_slope_deg": (int, float),
    "slope_cost": (int, float),
    "goals_per_map": int,
    "rovers_per_goal": int,
}

_KIND_NAMES = {str: "a string", int: "an integer", (int, float): "a number"}

#: Sites known by their files: a directory holding both needs no site.json.
BUILTIN_SITES: tuple[dict[str, Any], ...] = (
    {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "id": "gale-1m-v1",
        "description": "Gale crater (Marias Pass, sol 1051): HiRISE colour orthoimage and 1 m DEM, 25 tiles of 64 m",
        "image": "gale_hirise_ortho_z17_mosaic.tif",
        "dem": "missionDEM_gale_1m.tif",
        "sha256": {
            "image": "9357a4f4a08857c9720cd7b338749b2a827c3727bd5ccbdc791205c0a999adf7",
            "dem": "d4bdfb6c2de2fb9e5eaf9595d2645daf9051408a3c56300282768fcbcdb889dd",
        },
        "meters_per_pixel": 0.5,
        "cell_px": 4,
        "tile_cells": 32,
        "max_slope_deg": 10.0,
        "slope_cost": 4.0,
        "goals_per_map": 2,
        "rovers_per_goal": 10,
    },
)


def read_manifest(path: Path) -> dict[str, Any]:
    """A site.json, checked field by field (each problem names the file and the field)."""
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise TerrainFileError(path, f"not a readable site manifest ({error})") from None
    if not isinstance(manifest, dict):
        raise TerrainFileError(path, "must hold a JSON object")
    return check_manifest(path, manifest)


def check_manifest(path: Path, manifest: dict[str, Any]) -> dict[str, Any]:
    """The manifest itself, once every field is present, of its type and in range."""
    for key, kind in MANIFEST_FIELDS.items():
        value = manifest.get(key)
        if value is None or isinstance(value, bool) or not isinstance(value, kind):
            raise TerrainFileError(path, f"field {key!r} must be {_KIND_NAMES[kind]}; got {value!r}")
    if manifest["format"] != FORMAT or manifest["format_version"] != FORMAT_VERSION:
        raise TerrainFileError(path, f"is not a {FORMAT} manifest of version {FORMAT_VERSION}")
    if not manifest["id"].rsplit("-v", 1)[-1].isdigit():
        raise TerrainFileError(path, f"field 'id' must end in a version, like 'name-v1'; got {manifest['id']!r}")
    for key in ("meters_per_pixel", "cell_px", "tile_cells", "goals_per_map", "rovers_per_goal"):
        if manifest[key] <= 0:
            raise TerrainFileError(path, f"field {key!r} must be positive; got {manifest[key]!r}")
    sha256 = manifest.get("sha256", {})
    if not isinstance(sha256, dict) or set(sha256) - {"image", "dem"} or not all(isinstance(v, str) for v in sha256.values()):
        raise TerrainFileError(path, "field 'sha256' must map 'image' and/or 'dem' to the files' checksums (hex strings)")
    return manifest


def open_site(directory: Path) -> SiteSuite | None:
    """The site in ``directory`` (its site.json, or a built-in site whose files it holds), or None when it holds none."""
    if not directory.is_dir():
        return None
    if (directory / SITE_MANIFEST).is_file():
        return SiteSuite(directory, read_manifest(directory / SITE_MANIFEST))
    for manifest in BUILTIN_SITES:
        if (directory / manifest["image"]).is_file() and (directory / manifest["dem"]).is_file():
            return SiteSuite(directory, manifest)
    return None


class SiteSuite:
    """The tiles of one real site as a :class:`compare.suites.registry.Suite`."""

    default_seed = 0
    default_map_mode = ORACLE
    max_rovers = None

    def __init__(self, directory: str | Path, manifest: dict[str, Any]) -> None:
        self.directory = Path(directory)
        self.manifest = manifest
        m = manifest
        self.site = load_orbital(
            self.directory / m["image"], self.directory / m["dem"], meters_per_pixel=float(m["meters_per_pixel"]),
            cell_px=m["cell_px"], max_slope_deg=float(m["max_slope_deg"]), slope_cost=float(m["slope_cost"]),
        )  # fmt: skip
        for role, expected in m.get("sha256", {}).items():
            found = self.site.spec[role]["sha256"]
            if found != expected:
                raise TerrainFileError(
                    self.directory / m[role],
                    f"is not the file site {m['id']} was defined on (sha256 {found[:12]}..., expected {expected[:12]}...)",
                )
        tile = m["tile_cells"]
        rows, cols = self.site.shape[0] // tile, self.site.shape[1] // tile
        if rows * cols == 0:
            raise TerrainFileError(
                self.directory / m["image"],
                f"and its DEM make {self.site.shape[0]}x{self.site.shape[1]} cells, less than one tile of {tile}x{tile}",
            )
        self.tile_grid = (rows, cols)
        self.tiles = [(r, c) for r in range(rows) for c in range(cols)]
        self.id = m["id"]
        self.description = m["description"]
        self.default_maps = self.max_maps = len(self.tiles)
        #: every tile keeps its figure arrays and first rovers' paths (compare.execution.runner.figure_maps): the report's
        #: overview draws the paths of the whole site
        self.figure_maps = len(self.tiles)
        self.goals_per_map = m["goals_per_map"]
        self.rovers_per_goal = m["rovers_per_goal"]

    def unavailable_reason(self) -> str:
        return ""

    def family_of(self, index: int) -> str:
        return self.id.rsplit("-v", 1)[0]

    def terrain(self, index: int, seed: int) -> Terrain:
        """Tile ``index`` of the site (``seed`` is ignored: a site has one instance)."""
        if not 0 <= index < len(self.tiles):
            raise QuerySamplingError(f"{self.id} has {len(self.tiles)} tiles; map {index} asked for")
        tile_row, tile_col = self.tiles[index]
        n, px = self.manifest["tile_cells"], self.site.cell_px
        r0, c0 = tile_row * n, tile_col * n
        cost = self.site.cost[r0 : r0 + n, c0 : c0 + n]
        image = self.site.image[:, r0 * px : (r0 + n) * px, c0 * px : (c0 + n) * px]
        return Terrain(cost, image, cell_px=px, meters_per_cell=self.site.meters_per_cell, spec=self._tile_spec(index, r0, c0))

    def queries(self, index: int, world: Terrain, seed: int, rovers: int) -> list[GoalQueries]:
        return sample_queries(world, self.goals_per_map, rovers, Sampling(), seed, index)

    def record(self) -> dict:
        m = self.manifest
        return {
            "id": self.id,
            "source": "site",
            "site": {key: m[key] for key in MANIFEST_FIELDS if key not in ("format", "format_version")},
            "sha256": {role: self.site.spec[role]["sha256"] for role in ("image", "dem")},
            "tiles": list(self.tile_grid),
            "sampling": Sampling().record(),
        }

    def _tile_spec(self, index: int, r0: int, c0: int) -> dict:
        """The tile's place in the site: its cell offset and, for georeferenced sites, its transforms and CRS."""
        m = self.manifest
        spec: dict[str, Any] = {
            "site": self.id,
            "tile": list(self.tiles[index]),
            "cell_offset": [r0, c0],
            "params": {key: m[key] for key in ("meters_per_pixel", "cell_px", "tile_cells", "max_slope_deg", "slope_cost")},
            "files": {role: {key: self.site.spec[role][key] for key in ("file", "sha256")} for role in ("image", "dem")},
        }
        georef = self.site.spec.get("georef")
        if georef:
            a, b, c, d, e, f = georef["cell_transform"]
            cell = [a, b, c + a * c0, d, e, f + e * r0]
            px = self.site.cell_px
            spec["georef"] = {
                "crs": georef["crs"],
                "cell_transform": cell,
                "pixel_transform": [a / px, b, cell[2], d, e / px, cell[5]],
            }
        return spec
