"""Benchmark suites: versioned ids for the maps and queries every planner of a run shares.

A suite fixes everything that decides *what* is planned: the map families
(generator id and parameters), how maps are assigned to families, goals per
map, rovers per goal, the query-sampling rule and a default seed.  When any
of these changes what an id produces, the id's version goes up, so results
stored under an id stay comparable.

:class:`Suite` is the protocol the runner needs; :class:`GeneratedSuite`
implements it with ``terrain.make``; :class:`compare.suites.dataset.DatasetSuite`
serves an expert dataset's split (``--suite DATASET_DIR``);
:class:`compare.suites.scenario.ScenarioSuite` the problems of MovingAI
scenario files (``--suite FILE.scen`` or a directory of them), which fix the
rovers of every goal themselves (:class:`FixedProblems`).  Another source of
maps (a folder of orbital images) joins by implementing the same protocol and
calling :func:`register_suite`.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Protocol, runtime_checkable

import terrain
from compare.suites.map_modes import MAP_MODES, ORACLE, PERCEIVED
from compare.suites.queries import GoalQueries, Sampling, sample_queries
from planners.seeds import int_seed, stream
from terrain import Terrain


class UnknownSuiteError(KeyError):
    """No suite of that name; the message lists close matches."""

    def __str__(self) -> str:
        return str(self.args[0])


class SuiteUnavailableError(RuntimeError):
    """The suite is defined but cannot be built here (e.g. its generator is missing)."""


@runtime_checkable
class Suite(Protocol):
    """What the runner needs from a source of maps and queries."""

    id: str
    description: str
    default_maps: int
    goals_per_map: int
    rovers_per_goal: int
    default_seed: int
    default_map_mode: str
    #: the most maps / rovers per goal the suite can serve (None: no limit)
    max_maps: int | None
    max_rovers: int | None

    def unavailable_reason(self) -> str:
        """Why the suite cannot be used here, or '' when it can."""

    def family_of(self, index: int) -> str:
        """The family label of map ``index`` (for the per-family breakdown)."""

    def terrain(self, index: int, seed: int) -> Terrain:
        """The ground-truth map ``index`` of the suite instance ``seed``."""

    def queries(self, index: int, world: Terrain, seed: int, rovers: int) -> list[GoalQueries]:
        """Goals of map ``index`` with ``rovers`` starts each, their optima from the exact expert."""

    def record(self) -> dict:
        """A JSON-able description of everything that decides the suite's content."""


@runtime_checkable
class FixedProblems(Protocol):
    """A suite whose files fix each map's goals and each goal's rovers (a scenario file), so a run has no ``--rovers``.

    Its tasks are one per goal, with K = that goal's number of rovers;
    ``goals_per_map`` and ``rovers_per_goal`` are the largest of those.
    """

    def rovers_per_goal_of(self, index: int) -> tuple[int, ...]:
        """The number of rovers of each goal of map ``index``, in goal order."""


def rover_counts(suite: Suite, maps: int) -> tuple[int, ...]:
    """The K values of a :class:`FixedProblems` suite's first ``maps`` maps, sorted."""
    return tuple(sorted({k for index in range(maps) for k in suite.rovers_per_goal_of(index)}))


@dataclass(frozen=True)
class Family:
    """One kind of map in a suite: a generator id and its parameters."""

    label: str
    generator: str
    params: Mapping[str, object] = field(default_factory=dict)


def map_seed(seed: int, index: int) -> int:
    """Seed of map ``index``: independent of every other map and of the number of maps."""
    return int_seed(stream(seed, index))


@dataclass(frozen=True)
class GeneratedSuite:
    """A suite whose maps come from ``terrain.make``; map i belongs to family ``i % len(families)``."""

    id: str
    description: str
    families: tuple[Family, ...]
    default_maps: int
    goals_per_map: int
    rovers_per_goal: int
    sampling: Sampling = field(default_factory=Sampling)
    default_seed: int = 0
    default_map_mode: str = ORACLE
    max_maps: ClassVar[None] = None
    max_rovers: ClassVar[None] = None

    def __post_init__(self) -> None:
        if not self.id.rsplit("-v", 1)[-1].isdigit():
            raise ValueError(f"suite id {self.id!r} must end in a version, like 'name-v1'")
        if not self.families:
            raise ValueError(f"suite {self.id!r} needs at least one map family")
        if self.default_map_mode not in MAP_MODES:
            raise ValueError(f"default_map_mode must be one of {MAP_MODES}; got {self.default_map_mode!r}")

    def unavailable_reason(self) -> str:
        known = terrain.available_generators()
        missing = sorted({f.generator for f in self.families} - set(known))
        return f"terrain generator {', '.join(missing)} is not registered" if missing else ""

    def family_of(self, index: int) -> str:
        return self.families[index % len(self.families)].label

    def terrain(self, index: int, seed: int) -> Terrain:
        reason = self.unavailable_reason()
        if reason:
            raise SuiteUnavailableError(f"suite {self.id} cannot be built here: {reason}")
        family = self.families[index % len(self.families)]
        return terrain.make(family.generator, seed=map_seed(seed, index), **dict(family.params))

    def queries(self, index: int, world: Terrain, seed: int, rovers: int) -> list[GoalQueries]:
        return sample_queries(world, self.goals_per_map, rovers, self.sampling, seed, index)

    def record(self) -> dict:
        return {
            "id": self.id,
            "source": "generated",
            "families": [{"label": f.label, "generator": f.generator, "params": dict(f.params)} for f in self.families],
            "goals_per_map": self.goals_per_map,
            "rovers_per_goal": self.rovers_per_goal,
            "sampling": self.sampling.record(),
        }


_SUITES: dict[str, Suite] = {}


def register_suite(suite: Suite, *, replace: bool = False) -> None:
    """Make a suite available by its id."""
    if not isinstance(suite, Suite):
        raise TypeError(f"{suite!r} does not implement the compare.suites.registry.Suite protocol")
    if suite.id in _SUITES and not replace:
        raise ValueError(f"a suite named {suite.id!r} is already registered; pass replace=True to override it")
    _SUITES[suite.id] = suite


def available_suites() -> dict[str, Suite]:
    """Registered suites by id."""
    return dict(sorted(_SUITES.items()))


def get_suite(name: str) -> Suite:
    """The suite registered as ``name``, the problems of a MovingAI ``.scen`` file or of a directory holding some,
    the tiles of the real site (image + DEM) in directory ``name``, or the test split of the expert dataset there.

    Unknown names fail with close matches; a bad scenario or map file raises ``terrain.TerrainFileError``.
    """
    if name in _SUITES:
        return _SUITES[name]
    if not name.strip():
        raise UnknownSuiteError(f"an empty suite name; available: {', '.join(sorted(_SUITES))}, or a path (docs/suites.md)")
    path = Path(name)
    if path.is_file() and path.suffix != ".scen":
        raise UnknownSuiteError(f"{name!r} is a file but not a MovingAI .scen file; a suite from files is a .scen file, "
                                "a directory of them, a site directory or an expert dataset directory")  # fmt: skip
    if path.suffix == ".scen" or (path.is_dir() and any(path.glob("*.scen"))):
        from compare.suites.scenario import ScenarioSuite

        return ScenarioSuite(path)
    if path.is_dir():
        from compare.suites.dataset import DatasetSuite
        from compare.suites.site import open_site
        from learned.storage import DatasetError

        site = open_site(path)  # an orbital image and a DEM (site.json, or a built-in site's files)
        if site is not None:
            return site
        try:
            return DatasetSuite(name)
        except DatasetError as error:
            raise UnknownSuiteError(f"{name!r} is a directory but not a usable expert dataset: {error}") from None
    close = difflib.get_close_matches(name, list(_SUITES), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else f"; available: {', '.join(sorted(_SUITES))}"
    raise UnknownSuiteError(f"unknown suite {name!r}{hint}")


# -- the built-in suites -------------------------------------------------------------
# Versions: bump the number whenever a change below alters the maps or queries an id produces.

register_suite(
    GeneratedSuite(
        id="grid64-v1",
        description="the paper's 64x64 grid maps (random rectangles, border wall)",
        families=(Family("rects", "grid-rects-v1", {"size": 64}),),
        default_maps=10,
        goals_per_map=2,
        rovers_per_goal=10,
    )
)
register_suite(
    GeneratedSuite(
        id="mixed64-v1",
        description="64x64 maps of three families, for the per-family breakdown",
        families=(
            Family("rects", "grid-rects-v1", {"size": 64}),
            Family("random", "grid-random-v1", {"size": 64, "density": 0.25}),
            Family("maze", "grid-maze-v1", {"size": 64, "decimation": 0.1}),
        ),
        default_maps=12,
        goals_per_map=2,
        rovers_per_goal=10,
    )
)
register_suite(
    GeneratedSuite(
        id="maze28-v1",
        description="28x28 DFS mazes (GPPN), starts in distance bands (Neural A*)",
        families=(Family("maze", "grid-maze-v1", {"size": 28}),),
        default_maps=10,
        goals_per_map=2,
        rovers_per_goal=9,
        sampling=Sampling("bands", ((0.55, 0.70), (0.70, 0.85), (0.85, 1.0))),
    )
)
register_suite(
    GeneratedSuite(
        id="mars128-v1",
        description="synthetic Mars, 128-px images planned as 32x32 cells of 4 px",
        families=(Family("mars", "mars-synth-v1", {"size": 128, "cell_px": 4}),),
        default_maps=10,
        goals_per_map=2,
        rovers_per_goal=10,
        default_map_mode=PERCEIVED,
    )
)
register_suite(
    GeneratedSuite(
        id="grid16-v1",
        description="tiny 16x16 maps of two families, for smoke tests",
        families=(
            Family("random", "grid-random-v1", {"size": 16, "density": 0.2}),
            Family("rects", "grid-rects-v1", {"size": 16}),
        ),
        default_maps=4,
        goals_per_map=2,
        rovers_per_goal=4,
    )
)

DEFAULT_SUITE = "grid64-v1"
