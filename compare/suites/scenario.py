"""MovingAI scenario files as a suite: ``compare run --suite FILE.scen`` (or a directory of them).

The grid benchmarks' problems are run as stored, nothing sampled: map i of
the suite is the i-th ``.scen`` file (sorted by name) and the ``.map`` it
names, found beside it.  The problems of a map that share a goal are one
multi-rover task (K = the number of them); in the benchmark files every goal
differs, so each problem is its own K = 1 task, as the benchmarks time them.
The file's bucket of each problem is stored as its band and its position in
the file with it, so every result traces back to a scenario line.

Each path is scored against the exact optimum computed here (the path of the
exact backward Dijkstra, as for every suite), never against the file's
optimal length: that length is stored beside it, and one that differs from
the exact optimum by more than the file's own arithmetic explains
(:func:`terrain.movingai.agrees_with_file`) is flagged as a data error.

The suite id names the file (or directory) and carries a hash of every
file's content and of the selection, so two selections, or an edited file,
never share a default results directory, and a resumed run refuses files
that changed.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compare.suites.map_modes import ORACLE
from compare.suites.queries import GoalQueries, StatedProblems, exact_optima
from planners.dijkstra import cost_to_go
from terrain import Terrain, TerrainFileError
from terrain.grid import file_sha256
from terrain.movingai import Scenarios, agrees_with_file, check_scenarios, load_movingai, read_scenarios

SUFFIX = ".scen"
#: The synthetic and street sets of the benchmark, told apart by their maps' names; any other map is its own family.
_FAMILIES = (
    (re.compile(r"random\d+-\d+-\d+"), "random"),
    (re.compile(r"maze\d+-\d+-\d+"), "maze"),
    (re.compile(r"\d+room_\d+"), "room"),
    (re.compile(r"[A-Z][A-Za-z]+_\d_\d+"), "street"),
)


class SelectionError(ValueError):
    """A ``--buckets`` or ``--max-problems`` value that is malformed or selects nothing."""


def family_of_map(name: str) -> str:
    """The benchmark set of a map (``random``, ``maze``, ``room``, ``street``), or the map's own name (game maps)."""
    stem = name.removesuffix(".map")
    return next((family for pattern, family in _FAMILIES if pattern.fullmatch(stem)), stem)


@dataclass(frozen=True)
class Buckets:
    """A set of buckets as merged half-open ranges ``[low, high)`` (``high`` None: no upper end)."""

    ranges: tuple[tuple[int, int | None], ...]

    def contains(self, buckets: np.ndarray) -> np.ndarray:
        """Boolean mask of the ``buckets`` in the set."""
        keep = np.zeros(len(buckets), dtype=bool)
        for low, high in self.ranges:
            keep |= (buckets >= low) & (buckets < (np.inf if high is None else high))
        return keep

    def text(self) -> str:
        """The canonical spelling: equal sets of buckets give equal text (and so the same experiment)."""
        parts = []
        for low, high in self.ranges:
            parts.append(str(low) if high == low + 1 else f"{low}:{'' if high is None else high}")
        return ",".join(parts)


def parse_buckets(text: str) -> Buckets:
    """``--buckets``: a comma-separated list of buckets ``7`` and ranges ``10:20`` (10 to 19), ``50:``, ``:5``, as slices."""
    ranges = []
    for item in text.split(","):
        if not item.strip():
            raise SelectionError(f"--buckets {text!r} has an empty entry; give a bucket (7) or a range (10:20, 50:, :5)")
        low, colon, high = item.strip().partition(":")
        try:
            start = int(low) if low.strip() else 0
            end = (int(high) if high.strip() else None) if colon else start + 1
        except ValueError:
            raise SelectionError(
                f"--buckets {text!r}: {item.strip()!r} is not a bucket (7) or a range (10:20, 50:, :5)"
            ) from None
        if start < 0 or (end is not None and end <= start):
            raise SelectionError(
                f"--buckets {text!r}: {item.strip()!r} is empty or negative (a range low:high needs 0 <= low < high)"
            )
        ranges.append((start, end))
    return Buckets(_merged(ranges))


def _merged(ranges: list[tuple[int, int | None]]) -> tuple[tuple[int, int | None], ...]:
    """Sorted, with overlapping or touching ranges joined, so that one set of buckets has one spelling."""
    out: list[tuple[int, float]] = []
    for low, high in sorted((low, np.inf if high is None else high) for low, high in ranges):
        if out and low <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], high))
        else:
            out.append((low, high))
    return tuple((int(low), None if high == np.inf else int(high)) for low, high in out)


def select_problems(scenarios: Scenarios, buckets: Buckets | None, max_problems: int | None) -> np.ndarray:
    """Indices (file order) of the problems kept: those in ``buckets``, then at most ``max_problems`` of them,
    spread evenly over the file's order (which is by bucket), so that a small selection still spans every difficulty."""
    keep = np.flatnonzero(buckets.contains(scenarios.buckets)) if buckets is not None else np.arange(len(scenarios))
    if max_problems is not None and len(keep) > max_problems:
        keep = keep[np.arange(max_problems) * len(keep) // max_problems]
    return keep


def group_by_goal(goals: np.ndarray, width: int) -> list[np.ndarray]:
    """Positions of ``goals`` (n, 2) grouped by cell: groups in order of first appearance, each in the given order."""
    if len(goals) == 0:
        return []
    keys = goals[:, 0] * width + goals[:, 1]
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return [np.flatnonzero(inverse == group) for group in np.argsort(first, kind="stable")]


def scenario_files(source: Path) -> list[Path]:
    """The ``.scen`` files of ``source`` (itself, or those in the directory, sorted by name)."""
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.suffix == SUFFIX and p.is_file())
        if not files:
            raise TerrainFileError(source, f"holds no {SUFFIX} file")
        return files
    if source.suffix != SUFFIX:
        raise TerrainFileError(source, f"is not a MovingAI scenario file (a {SUFFIX} file)")
    return [source]


def map_beside(scenario: Path, name: str) -> Path:
    """The ``.map`` a scenario file names, in the scenario's folder (the name as given, or its last part)."""
    tried = [scenario.parent / name, scenario.parent / Path(name).name]
    found = next((path for path in tried if path.is_file()), None)
    if found is None:
        raise TerrainFileError(scenario, f"names the map {name!r}, which is not beside it ({tried[-1]} is missing)")
    return found


@dataclass(frozen=True, eq=False)
class _Map:
    """One scenario file with its map, and the problems of it the suite runs."""

    scenario: Path
    map_path: Path
    problems: Scenarios
    groups: tuple[np.ndarray, ...]  # indices into the file's problems, one array per goal
    scenario_sha256: str
    map_sha256: str

    @property
    def family(self) -> str:
        return family_of_map(self.map_path.name)

    def record(self) -> dict:
        return {
            "scenario": self.scenario.name, "scenario_sha256": self.scenario_sha256, "map": self.map_path.name,
            "map_sha256": self.map_sha256, "problems": int(sum(len(g) for g in self.groups)),
            "of": len(self.problems),
        }  # fmt: skip


class ScenarioSuite:
    """The problems of MovingAI ``.scen`` files (one file, or every one in a directory) as a :class:`Suite`.

    Every file and its map are read and checked here (a malformed file, a
    missing map, a start or goal on an obstacle raise :class:`TerrainFileError`),
    so a run refuses bad input before any work.  Maps left with no problem by
    the selection are dropped; a selection that keeps no problem at all is a
    :class:`SelectionError`.
    """

    default_seed = 0
    default_map_mode = ORACLE

    def __init__(self, source: str | Path, buckets: Buckets | None = None, max_problems: int | None = None) -> None:
        self.source = Path(source)
        if max_problems is not None and max_problems < 1:
            raise SelectionError(f"--max-problems must be at least 1; got {max_problems}")
        self.buckets, self.max_problems = buckets, max_problems
        maps = [self._read(path) for path in scenario_files(self.source)]
        self._maps = [m for m in maps if m.groups]
        if not self._maps:
            found = sorted({int(b) for m in maps for b in m.problems.buckets})
            raise SelectionError(
                f"{self._selection_text()} selects no problem of {self.source.name} (its buckets run from {found[0]} to {found[-1]})"
            )
        self.default_maps = self.max_maps = len(self._maps)
        self.goals_per_map = max(len(m.groups) for m in self._maps)
        self.rovers_per_goal = self.max_rovers = max(len(g) for m in self._maps for g in m.groups)
        name = self.source.resolve().name.removesuffix(SUFFIX).removesuffix(".map")
        digest = hashlib.sha256(json.dumps([self._selection(), [m.record() for m in self._maps]], sort_keys=True).encode())
        self.id = f"scen-{name}-{digest.hexdigest()[:8]}"
        problems = sum(m.record()["problems"] for m in self._maps)
        names = ", ".join(m.map_path.name.removesuffix(".map") for m in self._maps[:3]) + (", ..." if len(self._maps) > 3 else "")
        selected = f", {self._selection_text()}" if buckets is not None or max_problems is not None else ""
        self.description = f"MovingAI scenarios: {problems} problems on {len(self._maps)} map(s) ({names}){selected}"

    def _read(self, path: Path) -> _Map:
        problems = read_scenarios(path)
        map_path = map_beside(path, problems.map_name)
        world = load_movingai(map_path)
        check_scenarios(world, problems)
        chosen = select_problems(problems, self.buckets, self.max_problems)
        groups = tuple(chosen[g] for g in group_by_goal(problems.goals[chosen], world.shape[1]))
        return _Map(path, map_path, problems, groups, file_sha256(path), world.spec["sha256"])

    def _selection(self) -> dict:
        return {"buckets": None if self.buckets is None else self.buckets.text(), "max_problems": self.max_problems}

    def _selection_text(self) -> str:
        parts = [f"--buckets {self.buckets.text()}"] if self.buckets is not None else []
        parts += [f"--max-problems {self.max_problems}"] if self.max_problems is not None else []
        return " ".join(parts) or "the selection"

    def unavailable_reason(self) -> str:
        return ""

    def family_of(self, index: int) -> str:
        return self._maps[index].family

    def rovers_per_goal_of(self, index: int) -> tuple[int, ...]:
        """The number of problems of each goal of map ``index``, in goal order (the K of its tasks)."""
        return tuple(len(g) for g in self._maps[index].groups)

    def terrain(self, index: int, seed: int) -> Terrain:
        """The map of scenario file ``index`` (``seed`` is ignored: the files have one instance)."""
        entry = self._maps[index]
        world = load_movingai(entry.map_path)
        if world.spec["sha256"] != entry.map_sha256:
            raise TerrainFileError(entry.map_path, "changed since this run read it; its stored results would not be comparable")
        return world

    def queries(self, index: int, world: Terrain, seed: int, rovers: int) -> list[GoalQueries]:
        """The selected problems of map ``index`` grouped by goal (``rovers`` is ignored: each goal has the file's)."""
        entry = self._maps[index]
        out = []
        for group in entry.groups:
            goal = (int(entry.problems.goals[group[0], 0]), int(entry.problems.goals[group[0], 1]))
            starts = entry.problems.starts[group]
            optimum = exact_optima(cost_to_go(world, goal), starts)
            stated = entry.problems.optimal[group]
            agrees = agrees_with_file(optimum, stated)
            out.append(GoalQueries(goal, starts, optimum, entry.problems.buckets[group], StatedProblems(group, stated, agrees)))
        return out

    def record(self) -> dict:
        return {
            "id": self.id,
            "source": "movingai-scenarios",
            "grouping": "problems sharing a goal form one task",
            "selection": self._selection(),
            "maps": [m.record() for m in self._maps],
        }
