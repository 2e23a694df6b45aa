"""Crops of MovingAI benchmark maps as a map family: ``movingai-crops-v1``.

The learned planners are trained on synthetic maps; windows of the benchmark's
real maps (game levels, rooms, cities, random fields) score them on families
they never saw, through the same dataset builder and suites as any generator.

Where and what are separate parameters.  ``source`` says where the ``.map``
files lie (one file, or a directory whose ``*.map`` files are all used);
``files`` says which maps, by name and sha256 of the file's bytes.  A call
that does not pin every file hashes what it finds and records the pins in
``spec["params"]``, so a dataset's manifest names its maps by content and
rebuilds anywhere the same files lie (pass that machine's ``source``); a
file whose bytes differ from its pin is refused.

The seed picks the source map first (uniformly over the sorted names, so
:func:`family` knows it without reading a file), then the window: offsets
in random order, rejected until the largest connected free region of the
crop covers enough of it.  A map with at most ``tries`` window positions has
all of them tried, a larger one ``tries`` random draws; a map without such a
crop is an error naming it.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np

from .generators import grid_shape, register_generator
from .grid import Terrain, TerrainError, file_sha256
from .moves import largest_region
from .movingai import read_map
from .params import flag, in_range, positive_integer

GENERATOR = "movingai-crops-v1"
_SHA256 = re.compile(r"[0-9a-f]{64}")


def _found(source: str) -> dict[str, Path]:
    """The ``.map`` files ``source`` names, by file name."""
    path = Path(source)
    if path.is_file():
        return {path.name: path}
    if not path.is_dir():
        raise TerrainError(f"{source}: no such MovingAI .map file or directory")
    found = {p.name: p for p in sorted(path.glob("*.map")) if p.is_file()}
    if not found:
        raise TerrainError(f"{source}: a directory without .map files")
    return found


def _wanted(files: object, found: dict[str, Path], source: str) -> dict[str, str | None]:
    """Name -> pinned sha256 (None when not pinned) of the maps to use."""
    if files is None:
        return dict.fromkeys(found)
    if isinstance(files, list) and files and all(isinstance(name, str) for name in files):
        wanted: dict[str, str | None] = dict.fromkeys(files)
    elif isinstance(files, dict) and files and all(isinstance(v, str) and _SHA256.fullmatch(v) for v in files.values()):
        wanted = dict(files)
    else:
        raise TerrainError(
            f"files must be a list of .map file names or an object of name -> sha256 (64 lowercase hex digits); got {files!r:.80}"
        )
    missing = sorted(set(wanted) - set(found))
    if missing:
        raise TerrainError(f"{source}: has no {missing[0]} (files names it)")
    return wanted


@functools.lru_cache(maxsize=16)
def _parsed(path: str, sha256: str) -> np.ndarray:
    """The obstacle grid of the file whose bytes hash to ``sha256`` (cached by content: parsing a 512x512 map takes 50 ms)."""
    blocked = read_map(path)
    if file_sha256(path) != sha256:
        raise TerrainError(f"{path}: changed while it was being read")
    blocked.flags.writeable = False
    return blocked


def _blocked(path: Path, pinned: str) -> np.ndarray:
    digest = file_sha256(path)
    if digest != pinned:
        raise TerrainError(
            f"{path}: its sha256 is {digest[:16]}..., not the pinned {pinned[:16]}... "
            "(another version of this map, or its line endings were converted)"
        )
    return _parsed(str(path), digest)


def _check_fits(path: Path, blocked: np.ndarray, window: tuple[int, int], shape: tuple[int, int], border: bool) -> None:
    if blocked.shape[0] < window[0] or blocked.shape[1] < window[1]:
        inside = " inside its border wall" if border else ""
        raise TerrainError(
            f"{path}: {blocked.shape[0]}x{blocked.shape[1]} cells, smaller than the {window[0]}x{window[1]} window "
            f"a {shape[0]}x{shape[1]} crop needs{inside}"
        )


def _framed(window: np.ndarray, border: bool) -> np.ndarray:
    """The crop's obstacle map: the window itself, or the window inside a one-cell wall."""
    return np.pad(window, 1, constant_values=True) if border else window.copy()


def _region_coverage(blocked: np.ndarray) -> tuple[float, float]:
    """(largest connected free region / cells, largest region / free cells) of an obstacle map."""
    largest = int(np.count_nonzero(largest_region(~blocked)))
    if largest == 0:
        return 0.0, 0.0
    return largest / blocked.size, largest / int(np.count_nonzero(~blocked))


def _crop(rng: np.random.Generator, path: Path, blocked: np.ndarray, window: tuple[int, int], border: bool,
          least: tuple[float, float], tries: int) -> tuple[tuple[int, int], np.ndarray, tuple[float, float]]:  # fmt: skip
    """(offset, crop, coverage) of the first window position, in seeded order, whose crop is connected enough."""
    cols = blocked.shape[1] - window[1] + 1
    positions = (blocked.shape[0] - window[0] + 1) * cols
    order = rng.permutation(positions) if positions <= tries else rng.integers(positions, size=tries)
    for position in order.tolist():
        r, c = divmod(position, cols)
        crop = _framed(blocked[r : r + window[0], c : c + window[1]], border)
        coverage = _region_coverage(crop)
        if coverage[0] >= least[0] and coverage[1] >= least[1]:
            return (r, c), crop, coverage
    tried = f"none of its {positions} window positions" if positions <= tries else f"none of {tries} random window positions"
    raise TerrainError(
        f"{path}: {tried} gives a crop whose largest connected free region covers {least[0]:.0%} of its cells and "
        f"{least[1]:.0%} of its free cells; lower min_region_fraction / min_region_share, or use another map"
    )


def _source_index(rng: np.random.Generator, count: int) -> int:
    """The seed's first draw picks the source map; :func:`family` repeats it."""
    return int(rng.integers(count))


def family(params: dict, seed: int) -> str:
    """The source map's name (file name without ``.map``) of the crop ``seed`` makes, without reading any file."""
    files = params.get("files")
    if not isinstance(files, dict) or not files:
        return GENERATOR
    names = sorted(files)
    return Path(names[_source_index(np.random.default_rng(seed), len(names))]).stem



@register_generator(
    GENERATOR, "windows of MovingAI benchmark maps (source=PATH), seeded and connected enough, border wall", family=family
)
def movingai_crops(
    rng: np.random.Generator,
    source: str | None = None,
    files: list[str] | dict[str, str] | None = None,
    size: int | tuple[int, int] = 64,
    border: bool = True,
    min_region_fraction: float = 0.3,
    min_region_share: float = 0.9,
    tries: int = 1000,
) -> Terrain:
    """A ``size`` crop of one of the maps: with ``border`` a window of ``size - 2``
    inside a one-cell wall, as the paper's grid maps have (the grid networks were
    trained with it).  The crop's largest connected free region must cover at
    least ``min_region_fraction`` of its cells and ``min_region_share`` of its
    free cells.  ``spec`` records the source file, its sha256 and the window's
    offset (row, col) in it."""
    if not isinstance(source, str) or not source:
        raise TerrainError(f"{GENERATOR} needs source=PATH: a MovingAI .map file or a directory of .map files")
    shape = grid_shape(size)
    border = flag(border, "border")
    if border and min(shape) < 3:
        raise TerrainError(f"a crop with a border wall needs at least 3x3 cells; got {shape[0]}x{shape[1]}")
    least = tuple(in_range(value, name, 0.0, 1.0, open_low=True)
                  for value, name in ((min_region_fraction, "min_region_fraction"), (min_region_share, "min_region_share")))
    tries = positive_integer(tries, "tries")
    window = (shape[0] - 2, shape[1] - 2) if border else shape
    found = _found(source)
    wanted = _wanted(files, found, source)
    pins = {name: pin or file_sha256(found[name]) for name, pin in wanted.items()}
    if any(pin is None for pin in wanted.values()):  # maps hashed just now are checked in full, before any is used
        for name in sorted(pins):
            _check_fits(found[name], _parsed(str(found[name]), pins[name]), window, shape, border)
    name = sorted(pins)[_source_index(rng, len(pins))]
    path = found[name]
    blocked = _blocked(path, pins[name])
    _check_fits(path, blocked, window, shape, border)
    offset, crop, coverage = _crop(rng, path, blocked, window, border, least, tries)
    spec = {
        "params": {"files": pins},
        "family": Path(name).stem,
        "source": {"file": name, "sha256": pins[name], "shape": list(blocked.shape)},
        "offset": list(offset),
        "window": list(window),
        "region_fraction": round(coverage[0], 6),
        "region_share": round(coverage[1], 6),
        "obstacle_fraction": float(crop.mean()),
    }
    return Terrain.from_obstacles(crop, spec=spec)
