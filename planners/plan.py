"""What a planner returns (`Plan`, `RoverPlan`, `Status`) and what limits it (`Budget`)."""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


class Status(enum.StrEnum):
    """How one rover's query ended."""

    SOLVED = "solved"
    NO_PATH = "no_path"  # the planner proved the goal unreachable
    TIMEOUT = "timeout"  # the budget ran out first
    COLLISION = "collision"  # a rollout entered an obstacle or left the map
    LOOP = "loop"  # a rollout revisited a cell
    STEP_LIMIT = "step_limit"  # a rollout ran out of steps
    INVALID = "invalid"  # the start itself is outside the map or on an obstacle
    NO_PLAN = "no_plan"  # the planner's own estimate of the map has no path (no proof: the true map may have one)


@dataclass(frozen=True)
class Budget:
    """Limits for one rover's query; shared setup work must fit them too.

    ``seconds`` is wall time; ``expansions`` counts expanded cells (search) or
    iterations (sampling planners). Only a count budget is reproducible.
    """

    seconds: float | None = None
    expansions: int | None = None

    def __post_init__(self) -> None:
        if self.seconds is not None and not (self.seconds > 0 and math.isfinite(self.seconds)):
            raise ValueError(f"budget seconds must be a positive number; got {self.seconds!r}")
        if self.expansions is not None and (
            isinstance(self.expansions, bool) or int(self.expansions) != self.expansions or self.expansions < 1
        ):
            raise ValueError(f"budget expansions must be a positive integer; got {self.expansions!r}")

    @classmethod
    def coerce(cls, value: Budget | float | int | None) -> Budget:
        """Accept a Budget, a number of seconds, or None (unlimited)."""
        if value is None:
            return cls()
        if isinstance(value, Budget):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return cls(seconds=float(value))
        raise TypeError(f"budget must be a Budget, a number of seconds or None; got {value!r}")

    def deadline(self) -> float:
        """perf_counter() value at which the time budget ends (inf if none)."""
        return math.inf if self.seconds is None else time.perf_counter() + self.seconds

    @property
    def max_expansions(self) -> int:
        return np.iinfo(np.int64).max if self.expansions is None else int(self.expansions)


@dataclass(frozen=True, eq=False)
class RoverPlan:
    """One rover's result.

    ``path`` is an (n, 2) int array of (row, col) cells, or for any-angle
    planners an (n, 2) float array of (x, y) waypoints (cell (r, c) has its
    centre at x = c + 0.5, y = r + 0.5). ``cost`` is inf unless SOLVED.
    """

    start: tuple[int, int]
    status: Status
    path: np.ndarray = field(default_factory=lambda: np.empty((0, 2), dtype=np.int64))
    cost: float = math.inf
    expansions: int = 0
    samples: int = 0
    message: str = ""

    @property
    def solved(self) -> bool:
        return self.status is Status.SOLVED


#: Status of each code of :attr:`RoverBatch.codes`, in the enum's order.
STATUSES: tuple[Status, ...] = tuple(Status)
CODE = {status: np.int8(code) for code, status in enumerate(STATUSES)}


@dataclass(frozen=True, eq=False)
class RoverBatch:
    """K rovers' results as arrays: what batched planners build and what the harness reads.

    Rover k's path is ``points[offsets[k]:offsets[k + 1]]`` -- (row, col)
    int64 cells, or (x, y) float64 waypoints for any-angle planners. Only
    rovers with something to say have an entry in ``messages`` (any mapping:
    a planner may make its sentences lazily, when read). Arrays make
    K rovers cost one allocation each instead of K objects; the per-rover
    view (:meth:`rover`) is built only when asked for.
    """

    starts: np.ndarray  # (K, 2) int64
    codes: np.ndarray  # (K,) int8 indices into STATUSES
    costs: np.ndarray  # (K,) float64, inf unless SOLVED
    offsets: np.ndarray  # (K + 1,) int64
    points: np.ndarray  # (offsets[-1], 2)
    expansions: np.ndarray  # (K,) int64
    samples: np.ndarray  # (K,) int64
    messages: Mapping[int, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.codes)

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    def path(self, k: int) -> np.ndarray:
        return self.points[self.offsets[k] : self.offsets[k + 1]]

    def rover(self, k: int) -> RoverPlan:
        start = self.starts[k]
        return RoverPlan(
            (int(start[0]), int(start[1])), STATUSES[self.codes[k]], self.path(k), float(self.costs[k]),
            int(self.expansions[k]), int(self.samples[k]), self.messages.get(k, ""),
        )  # fmt: skip

    @classmethod
    def build(
        cls,
        starts: np.ndarray,
        codes: np.ndarray,
        costs: np.ndarray,
        offsets: np.ndarray,
        points: np.ndarray,
        expansions: np.ndarray | None = None,
        samples: np.ndarray | None = None,
        messages: Mapping[int, str] | None = None,
    ) -> RoverBatch:
        """A batch with its arrays in the stored dtypes; counters default to zero."""
        k = len(codes)
        zeros = np.zeros(k, dtype=np.int64)
        return cls(
            np.asarray(starts, dtype=np.int64).reshape(k, 2), np.asarray(codes, dtype=np.int8), np.asarray(costs, dtype=np.float64),
            np.asarray(offsets, dtype=np.int64), points, zeros if expansions is None else np.asarray(expansions, dtype=np.int64),
            zeros if samples is None else np.asarray(samples, dtype=np.int64), messages or {},
        )  # fmt: skip

    @classmethod
    def from_rovers(cls, rovers: list[RoverPlan], any_angle: bool = False) -> RoverBatch:
        """Pack per-rover results (the planners that solve one rover at a time).

        Paths keep their values: a cell path of floats stays float, so the
        judge can refuse it rather than have it rounded here.
        """
        paths = [_two_columns(rover.path, k) for k, rover in enumerate(rovers)]
        offsets = np.zeros(len(rovers) + 1, dtype=np.int64)
        np.cumsum([len(path) for path in paths], out=offsets[1:])
        points = np.concatenate([np.empty((0, 2), dtype=np.float64 if any_angle else np.int64), *paths])
        if np.issubdtype(points.dtype, np.integer):
            points = points.astype(np.int64, copy=False)
        return cls.build(
            np.array([rover.start for rover in rovers], dtype=np.int64).reshape(-1, 2),
            np.array([CODE[Status(rover.status)] for rover in rovers], dtype=np.int8),
            np.array([rover.cost for rover in rovers], dtype=np.float64),
            offsets,
            points,
            np.array([rover.expansions for rover in rovers], dtype=np.int64),
            np.array([rover.samples for rover in rovers], dtype=np.int64),
            {k: rover.message for k, rover in enumerate(rovers) if rover.message},
        )


def _two_columns(path: object, k: int) -> np.ndarray:
    array = np.asarray(path)
    if array.size == 0:
        return array.reshape(0, 2)
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"rover {k}'s path has shape {array.shape}, not (n, 2)")
    return array


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of one ``plan`` call: K rovers sharing one goal.

    ``setup_seconds`` is the once-per-(map, goal) work (a backward search, a
    forward pass, a roadmap); ``planning_seconds`` is the per-rover work for
    all K rovers together: the multi-rover wall-clock. The rovers are held
    as arrays (``batch``); ``rovers`` is the per-rover view, made on demand.
    """

    planner: str
    goal: tuple[int, int]
    batch: RoverBatch
    setup_seconds: float
    planning_seconds: float
    any_angle: bool = False
    device: str = "cpu"
    setup_expansions: int = 0
    #: seconds of ``solve_prefix`` for all K rovers (``path_prefix`` planners), after setup; None for the others
    prefix_seconds: float | None = None

    def __len__(self) -> int:
        return len(self.batch)

    def __getitem__(self, index: int) -> RoverPlan:
        return self.rovers[index]

    def __getstate__(self) -> dict:
        return {name: value for name, value in self.__dict__.items() if name != "rovers"}  # the view is rebuilt on demand

    @cached_property
    def rovers(self) -> tuple[RoverPlan, ...]:
        return tuple(self.batch.rover(k) for k in range(len(self.batch)))

    @property
    def statuses(self) -> list[Status]:
        return [STATUSES[code] for code in self.batch.codes.tolist()]

    @property
    def costs(self) -> np.ndarray:
        return self.batch.costs.copy()

    @property
    def paths(self) -> list[np.ndarray]:
        return [self.batch.path(k) for k in range(len(self.batch))]

    @property
    def total_seconds(self) -> float:
        return self.setup_seconds + self.planning_seconds
