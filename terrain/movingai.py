"""MovingAI grid benchmarks (Sturtevant 2012): ``.map`` files to Terrain, ``.scen`` files to problems.

The benchmark's movement rule is this project's on uniform maps (8-connected,
straight 1, diagonal sqrt(2), no corner cutting), so a map becomes a
uniform-cost Terrain and a scenario's optimal length is the exact optimum
of the same problem.  The format (movingai.com/benchmarks/formats.html):

* ``.map``: ``type octile``, ``height H``, ``width W``, ``map``, then H rows
  of W characters; ``.`` ``G`` ``S`` are passable, ``@`` ``O`` ``T`` ``W``
  are not.  The real files come with LF or CRLF line endings.
* ``.scen``: ``version 1`` (or ``version 1.0``), then one problem per line,
  nine tab-separated fields: bucket, map file, map width, map height, start
  x, start y, goal x, goal y, optimal length.  x is the column, y the row;
  the scenario gives the width first, the map gives the height first.

Every problem in a file raises :class:`TerrainFileError` with the line number.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .grid import Terrain, file_sha256
from .loaders import MAX_PIXELS, TerrainFileError, existing_file

PASSABLE = frozenset(".GS")
BLOCKED = frozenset("@OTW")
SCENARIO_VERSIONS = ("1", "1.0")
_BLOCKED_BYTES = [c.encode() for c in sorted(BLOCKED)]


@dataclass(frozen=True)
class Scenarios:
    """The problems of one ``.scen`` file, as arrays (one entry per problem, in file order).

    ``starts`` and ``goals`` are (n, 2) ``(row, col)`` cells; ``optimal`` is
    the file's optimal length (rounded to 8 decimals there); ``shape`` is the
    map size the file declares, ``(height, width)``.
    """

    path: Path
    map_name: str
    shape: tuple[int, int]
    buckets: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    optimal: np.ndarray

    def __len__(self) -> int:
        return len(self.buckets)

    def select(self, keep: np.ndarray) -> Scenarios:
        """The problems where ``keep`` (a boolean mask or an index array) says so."""
        return Scenarios(self.path, self.map_name, self.shape, self.buckets[keep], self.starts[keep], self.goals[keep],
                         self.optimal[keep])  # fmt: skip


def _lines(path: Path) -> list[str]:
    try:
        text = path.read_bytes().decode("ascii")
    except OSError as error:
        raise TerrainFileError(path, f"cannot be read ({error.strerror})") from None
    except UnicodeDecodeError as error:
        raise TerrainFileError(path, f"is not an ASCII MovingAI file (byte {error.start})") from None
    return text.splitlines()  # LF and CRLF alike


def _header_number(path: Path, lines: list[str], index: int, key: str) -> int:
    words = lines[index].split() if index < len(lines) else []
    if len(words) != 2 or words[0] != key or not words[1].isdigit() or int(words[1]) < 1:
        raise TerrainFileError(path, f"line {index + 1}: expected '{key} N' with N >= 1")
    return int(words[1])


def read_map(path: str | Path) -> np.ndarray:
    """The map's obstacle grid, True where blocked, shape (height, width)."""
    path = existing_file(path)
    lines = _lines(path)
    if not lines or lines[0].split() != ["type", "octile"]:
        raise TerrainFileError(path, "line 1: expected 'type octile' (not a MovingAI map)")
    height = _header_number(path, lines, 1, "height")
    width = _header_number(path, lines, 2, "width")
    if height * width > MAX_PIXELS:
        raise TerrainFileError(path, f"declares {height}x{width} cells, more than the limit of {MAX_PIXELS:,}")
    if len(lines) < 4 or lines[3].strip() != "map":
        raise TerrainFileError(path, "line 4: expected 'map'")
    rows = [line.rstrip(" \t") for line in lines[4 : 4 + height]]  # a blank is no terrain character: trailing ones are padding
    if len(rows) < height:
        raise TerrainFileError(path, f"has {len(rows)} map rows; its header says height {height}")
    extra = [i for i, line in enumerate(lines[4 + height :], start=5 + height) if line.strip()]
    if extra:
        raise TerrainFileError(path, f"line {extra[0]}: text after the {height} map rows")
    grid = np.empty((height, width), dtype=bool)
    for r, row in enumerate(rows):
        if len(row) != width:
            raise TerrainFileError(path, f"line {r + 5}: {len(row)} characters; the header says width {width}")
        unknown = set(row) - PASSABLE - BLOCKED
        if unknown:
            raise TerrainFileError(path, f"line {r + 5}: unknown terrain character {sorted(unknown)[0]!r}")
        grid[r] = np.isin(np.frombuffer(row.encode(), dtype="S1"), _BLOCKED_BYTES)
    return grid


def load_movingai(path: str | Path) -> Terrain:
    """A MovingAI ``.map`` as a uniform-cost Terrain (cost 1, obstacles inf); ``spec`` records the file and its hash."""
    path = Path(path)
    blocked = read_map(path)
    if blocked.all():
        raise TerrainFileError(path, "has no passable cell")
    spec = {"loader": "movingai", "file": path.name, "sha256": file_sha256(path)}
    return Terrain(np.where(blocked, np.inf, 1.0), spec=spec)


def read_scenarios(path: str | Path) -> Scenarios:
    """The problems of a ``.scen`` file (version 1), checked field by field."""
    path = existing_file(path)
    lines = _lines(path)
    words = lines[0].split() if lines else []
    if len(words) != 2 or words[0] != "version" or words[1] not in SCENARIO_VERSIONS:
        raise TerrainFileError(path, "line 1: expected 'version 1' (not a MovingAI scenario file, or another version)")
    parsed = []
    for number, line in enumerate(lines[1:], start=2):
        if line.strip():
            parsed.append(_problem(path, number, line))
    if not parsed:
        raise TerrainFileError(path, "holds no problem")
    names = {p[1] for p in parsed}
    shapes = {p[2] for p in parsed}
    if len(names) > 1 or len(shapes) > 1:
        raise TerrainFileError(path, f"mixes maps or map sizes ({', '.join(sorted(names))}); one file serves one map")
    buckets = np.array([p[0] for p in parsed], dtype=np.int64)
    starts = np.array([p[3] for p in parsed], dtype=np.int64)
    goals = np.array([p[4] for p in parsed], dtype=np.int64)
    optimal = np.array([p[5] for p in parsed], dtype=np.float64)
    return Scenarios(path, names.pop(), shapes.pop(), buckets, starts, goals, optimal)


def _problem(path: Path, number: int, line: str) -> tuple:
    fields = line.split("\t")
    if len(fields) != 9:
        fields = line.split()  # some tools rewrite the tabs as spaces; map names hold no spaces in the benchmark sets
    if len(fields) != 9:
        raise TerrainFileError(path, f"line {number}: {len(fields)} fields; a problem has 9")
    bucket, name, *numbers, optimal = fields
    try:
        bucket_n = int(bucket)
        width, height, sx, sy, gx, gy = (int(v) for v in numbers)
        length = float(optimal)
    except ValueError:
        raise TerrainFileError(
            path, f"line {number}: bucket, sizes and coordinates must be integers, the length a number"
        ) from None
    if width < 1 or height < 1 or bucket_n < 0 or not (length >= 0 and np.isfinite(length)):
        raise TerrainFileError(path, f"line {number}: sizes must be >= 1, the bucket and the length >= 0")
    for x, y, what in ((sx, sy, "start"), (gx, gy, "goal")):
        if not (0 <= x < width and 0 <= y < height):
            raise TerrainFileError(path, f"line {number}: {what} ({x}, {y}) is outside the {width}x{height} map")
    return bucket_n, name, (height, width), (sy, sx), (gy, gx), length


#: The benchmark files were computed with this value of sqrt(2): each diagonal move is 3.7e-10 short of the exact one.
FILE_SQRT2 = 1.414213562
#: Half a unit in the 8th decimal, the files' printing precision.
FILE_ROUNDING = 0.5e-8


def agrees_with_file(optimum: np.ndarray, file_length: np.ndarray) -> np.ndarray:
    """Whether exact optimal lengths equal the files' within what the files' own arithmetic explains.

    A path of length L has at most L / sqrt(2) diagonal moves, each printed
    (sqrt(2) - FILE_SQRT2) short, on top of the rounding to 8 decimals; a
    larger gap is a data error (the wrong map, an edited file), not noise;
    so is an unreachable goal (an infinite optimum), whatever the file says.
    """
    optimum, file_length = np.asarray(optimum, dtype=np.float64), np.asarray(file_length, dtype=np.float64)
    allowed = FILE_ROUNDING + (np.sqrt(2.0) - FILE_SQRT2) * optimum / np.sqrt(2.0) + 1e-12 * optimum
    return np.isfinite(optimum) & (np.abs(optimum - file_length) <= allowed)


def check_scenarios(world: Terrain, scenarios: Scenarios) -> None:
    """Refuse scenarios whose declared map size or cells do not fit ``world`` (the wrong map, or an edited file)."""
    if tuple(world.shape) != scenarios.shape:
        raise TerrainFileError(
            scenarios.path, f"is for a {scenarios.shape[0]}x{scenarios.shape[1]} map; {world.spec.get('file', 'this map')} is "
            f"{world.shape[0]}x{world.shape[1]}"
        )  # fmt: skip
    free = world.free
    for cells, what in ((scenarios.starts, "start"), (scenarios.goals, "goal")):
        blocked = np.flatnonzero(~free[cells[:, 0], cells[:, 1]])
        if len(blocked):
            r, c = cells[blocked[0]]
            raise TerrainFileError(scenarios.path, f"problem {blocked[0] + 1}: {what} (x {c}, y {r}) is a blocked cell")
