"""What a planner returns (`Plan`, `RoverPlan`, `Status`) and what limits it (`Budget`)."""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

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


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of one ``plan`` call: K rovers sharing one goal.

    ``setup_seconds`` is the once-per-(map, goal) work (a backward search, a
    forward pass, a roadmap); ``planning_seconds`` is the per-rover work for
    all K rovers together: the multi-rover wall-clock.
    """

    planner: str
    goal: tuple[int, int]
    rovers: tuple[RoverPlan, ...]
    setup_seconds: float
    planning_seconds: float
    any_angle: bool = False
    device: str = "cpu"
    setup_expansions: int = 0

    def __len__(self) -> int:
        return len(self.rovers)

    def __getitem__(self, index: int) -> RoverPlan:
        return self.rovers[index]

    @property
    def statuses(self) -> list[Status]:
        return [rover.status for rover in self.rovers]

    @property
    def costs(self) -> np.ndarray:
        return np.array([rover.cost for rover in self.rovers])

    @property
    def paths(self) -> list[np.ndarray]:
        return [rover.path for rover in self.rovers]

    @property
    def total_seconds(self) -> float:
        return self.setup_seconds + self.planning_seconds
