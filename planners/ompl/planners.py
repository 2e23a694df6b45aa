"""OMPL's sampling-based planners behind the Planner contract.

RRT*, Informed RRT*, BIT*, PRM*, FMT* and RRT-Connect from OMPL's official
Python bindings, on the grid seen as a continuous 2-D space (cell (r, c) has
its centre at x = c + 0.5, y = r + 0.5).  What is ours and what is OMPL's:

* OMPL plans; every motion it considers is accepted only by the exact
  segment-versus-obstacle-square test of :mod:`terrain.geometry` (compiled),
  so no returned segment touches an obstacle cell, by construction; states
  also keep ``margin`` from obstacles and the map border.
* A start the 8-connected move graph cannot join to the goal is NO_PATH
  without running OMPL: an obstacle-free polyline only ever crosses between
  cells through a shared edge or a corner whose four cells are free, which is
  a legal 8-connected move, so no continuous path exists either.  Otherwise a
  solve without an exact solution is TIMEOUT (approximate paths are never
  SOLVED).
* Each solve runs in a fresh worker process (:mod:`planners.ompl.process`):
  OMPL's random generator can be seeded only once per process.  With a count
  budget and a seed, a rover's path is reproducible; a time budget is not.
* Cost: on uniform maps the Euclidean length times the cell cost; on weighted
  maps the line integral of the cell cost along the path, which OMPL then
  minimises (see :mod:`planners.ompl.continuous`).

``import ompl`` happens only inside ``setup`` (and in the workers), so the rest
of the toolkit works, and ``compare list`` shows these planners as
unavailable, where the bindings cannot be imported.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from terrain import Cell, Terrain
from terrain.geometry import cell_centre, polyline_blocked, polyline_cost

from ..base import Planner
from ..dijkstra import cost_to_go
from ..plan import Budget, RoverPlan, Status
from ..seeds import int_seed
from . import process as ompl_process
from .process import OMPLUnavailable, ompl_problem
from .protocol import Job, Reply

__all__ = [
    "BITStarPlanner",
    "FMTStarPlanner",
    "InformedRRTStarPlanner",
    "OMPLPlanner",
    "OMPLUnavailable",
    "PRMStarPlanner",
    "RRTConnectPlanner",
    "RRTStarPlanner",
]


@dataclass(eq=False)
class _Query:
    """Per-(map, goal) state: the map, which starts can reach the goal, and PRM*'s open worker."""

    terrain: Terrain
    goal: Cell
    reachable: np.ndarray
    session: ompl_process.Session | None = None
    expansions: int = 0

    def close(self) -> None:
        if self.session is not None:
            self.session.finish()
            self.session = None


class OMPLPlanner(Planner):
    """Shared machinery of the OMPL planners; subclasses name the OMPL class and its settings."""

    tags = frozenset({"any_angle", "stochastic", "out_of_process"})
    ompl_class: ClassVar[str] = ""
    #: What one unit of ``Budget.expansions`` (and of ``iterations``) counts.
    count_unit: ClassVar[str] = "iterations"
    #: The count when neither ``iterations`` nor the budget gives one (an unlimited budget must still end).
    default_iterations: ClassVar[int] = 5000

    def __init__(
        self, *, margin: float = 0.05, iterations: int | None = None, simplify: bool = False, processes: int = 1
    ) -> None:
        self.margin = margin
        self.iterations = iterations
        self.simplify = simplify
        self.processes = processes

    @classmethod
    def unavailable_reason(cls) -> str:
        """Why this planner cannot run here ('' when it can): read by ``planners.available()``."""
        return ompl_problem()

    def ompl_params(self) -> dict[str, Any]:
        """Settings passed to the OMPL planner's setters (see ``planners.ompl.worker``)."""
        return {}

    # -- validation ------------------------------------------------------------------
    #: Accepted values of the OMPL settings that are numbers: (low, high, whether low itself is allowed).
    _RANGES: ClassVar[dict[str, tuple[float, float, bool]]] = {
        "range": (0.0, math.inf, False),
        "goal_bias": (0.0, 1.0, True),
        "rewire_factor": (0.0, math.inf, False),
        "radius_multiplier": (0.0, math.inf, False),
    }
    #: OMPL settings that count (positive integers); every other setting is a switch (true or false).
    _COUNTS: ClassVar[frozenset[str]] = frozenset({"samples_per_batch"})

    def _validate(self) -> None:
        """Reject bad hyperparameters when the planner is built, naming the parameter and what it accepts.

        Called at the end of every constructor, so that ``compare run`` refuses a
        bad value before any work instead of recording every task as an error.
        """
        if not (_is_number(self.margin) and 0.0 <= self.margin < 0.5):
            raise ValueError(f"margin must be in [0, 0.5) cell widths, so that cell centres stay valid; got {self.margin!r}")
        if self.iterations is not None and not _is_count(self.iterations):
            raise ValueError(f"iterations must be a positive integer or None; got {self.iterations!r}")
        if not _is_count(self.processes):
            raise ValueError(f"processes must be a positive integer; got {self.processes!r}")
        if not isinstance(self.simplify, bool):
            raise ValueError(f"simplify must be true or false; got {self.simplify!r}")
        for name, value in self.ompl_params().items():
            if name in self._COUNTS:
                if not _is_count(value):
                    raise ValueError(f"{name} must be a positive integer; got {value!r}")
            elif name in self._RANGES:
                low, high, closed = self._RANGES[name]
                if not (_is_number(value) and (value >= low if closed else value > low) and value <= high):
                    bounds = f"in [{low:g}, {high:g}]" if math.isfinite(high) else (f">= {low:g}" if closed else f"> {low:g}")
                    raise ValueError(f"{name} must be a finite number {bounds}; got {value!r}")
            elif not isinstance(value, bool):
                raise ValueError(f"{name} must be true or false; got {value!r}")

    # -- the contract ------------------------------------------------------------------
    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Query:
        problem = ompl_problem()
        if problem:
            raise OMPLUnavailable(problem)
        ompl_process.prepare()
        return _Query(terrain, goal, cost_to_go(terrain, goal).reachable)

    def solve_all(self, state: _Query, starts: list[Cell], budget: Budget, seeds: list[int | None]) -> list[RoverPlan]:
        results: list[RoverPlan | None] = [None] * len(starts)
        jobs, slots = [], []
        for i, (start, seed) in enumerate(zip(starts, seeds)):
            if start == state.goal:
                results[i] = RoverPlan(start, Status.SOLVED, np.array([cell_centre(start)]), 0.0, message="the start is the goal")
            elif not state.reachable[start]:
                results[i] = RoverPlan(
                    start, Status.NO_PATH, message="start and goal lie in different connected regions of the map"
                )
            else:
                jobs.append(self._job(state, start, budget, seed))
                slots.append(i)
        for i, reply in zip(slots, self._run(state, jobs)):
            results[i] = self._rover(state, starts[i], reply)
        return results  # type: ignore[return-value]

    # -- helpers -----------------------------------------------------------------------
    def _count(self, budget: Budget) -> int | None:
        """The solve's count: the smaller of the budget's and ``iterations``, whichever are set.

        With neither, a time budget alone decides (None); with no budget at
        all, ``default_iterations``.  So ``iterations`` is honoured under
        ``compare run``'s time budget too, and a count budget is never exceeded.
        """
        given = [n for n in (budget.expansions, self.iterations) if n is not None]
        if given:
            return int(min(given))
        return None if budget.seconds is not None else self.default_iterations

    def _job(self, state: _Query, start: Cell | None, budget: Budget, seed: int | None, kind: str = "solve") -> Job:
        count = self._count(budget)
        return Job(
            kind,
            np.array(state.terrain.cost),
            cell_centre(state.goal),
            None if start is None else cell_centre(start),
            self.ompl_class,
            self.ompl_params(),
            float(self.margin),
            None if count is None else int(count),
            budget.seconds,
            _fresh_seed() if seed is None else int(seed),
            self.simplify,
        )

    def _run(self, state: _Query, jobs: list[Job]) -> list[Reply]:
        return ompl_process.run_jobs(jobs, self.processes)

    def _rover(self, state: _Query, start: Cell, reply: Reply) -> RoverPlan:
        work = f"{reply.iterations} {self.count_unit}, {reply.motion_checks} motion checks, {reply.seconds:.3f} s in OMPL"
        counters = {"expansions": reply.iterations, "samples": reply.state_checks + reply.motion_checks}
        if reply.outcome != "exact":
            return RoverPlan(start, Status.TIMEOUT, message=f"no exact solution within the budget ({work})", **counters)
        cost = state.terrain.cost
        bad = polyline_blocked(cost, reply.waypoints)
        if bad >= 0:  # cannot happen with the exact motion validator; reported, never returned as SOLVED
            return RoverPlan(start, Status.COLLISION, message=f"OMPL returned segment {bad} touching an obstacle", **counters)
        note = ", simplified" if reply.simplified else ""
        return RoverPlan(
            start, Status.SOLVED, reply.waypoints, polyline_cost(cost, reply.waypoints), message=work + note, **counters
        )


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


def _is_count(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1


def _fresh_seed() -> int:
    """A seed from OS entropy, so that unseeded runs are independent but still seeded explicitly."""
    return int_seed(np.random.SeedSequence())


# -- the planners ------------------------------------------------------------------------


class RRTStarPlanner(OMPLPlanner):
    """OMPL's RRT*: asymptotically optimal; one tree per rover."""

    name = "rrtstar"
    description = "OMPL RRT*, asymptotically optimal (not exact), any-angle; exact segment checks; one solve per rover"
    ompl_class = "RRTstar"

    def __init__(
        self,
        *,
        range: float = 4.0,
        goal_bias: float = 0.05,
        rewire_factor: float = 1.1,
        k_nearest: bool = False,
        margin: float = 0.05,
        iterations: int | None = None,
        simplify: bool = False,
        processes: int = 1,
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.range = range
        self.goal_bias = goal_bias
        self.rewire_factor = rewire_factor
        self.k_nearest = k_nearest
        self._validate()

    def ompl_params(self) -> dict[str, Any]:
        return {
            "range": self.range,
            "goal_bias": self.goal_bias,
            "rewire_factor": self.rewire_factor,
            "k_nearest": self.k_nearest,
        }


class InformedRRTStarPlanner(RRTStarPlanner):
    """OMPL's Informed RRT*: RRT* that samples only where a better path can lie, once it has one."""

    name = "informed_rrtstar"
    description = "OMPL Informed RRT*, asymptotically optimal (not exact), any-angle; one solve per rover"
    ompl_class = "InformedRRTstar"


class BITStarPlanner(OMPLPlanner):
    """OMPL's BIT*: batches of informed samples searched in order of estimated path cost."""

    name = "bitstar"
    description = "OMPL BIT*, asymptotically optimal (not exact), any-angle; one solve per rover"
    ompl_class = "BITstar"
    default_iterations = 20000

    def __init__(
        self,
        *,
        samples_per_batch: int = 100,
        rewire_factor: float = 1.1,
        margin: float = 0.05,
        iterations: int | None = None,
        simplify: bool = False,
        processes: int = 1,
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.samples_per_batch = samples_per_batch
        self.rewire_factor = rewire_factor
        self._validate()

    def ompl_params(self) -> dict[str, Any]:
        return {"samples_per_batch": self.samples_per_batch, "rewire_factor": self.rewire_factor}


class FMTStarPlanner(OMPLPlanner):
    """OMPL's FMT*: a fixed batch of samples, searched outward like Dijkstra with lazy collision checks.

    The count budget (or ``iterations``) is the number of samples.  With a
    time budget alone, FMT* adds samples after a failed pass until the deadline.
    ``heuristics`` orders the search by cost-to-come plus an admissible
    cost-to-go (OMPL's option), which reaches the goal after far fewer cost evaluations.

    OMPL's FMT* uses the objective's motion cost as the distance of its
    neighbour searches too, so on weighted maps it gets a cost that is finite
    through obstacles (see ``planners.ompl.worker.GridSpace.objective``).
    """

    name = "fmt"
    description = "OMPL FMT*, asymptotically optimal in the sample count (not exact), any-angle; one solve per rover"
    ompl_class = "FMT"
    count_unit = "samples"

    def __init__(
        self,
        *,
        radius_multiplier: float = 1.1,
        heuristics: bool = True,
        margin: float = 0.05,
        iterations: int | None = None,
        simplify: bool = False,
        processes: int = 1,
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.radius_multiplier = radius_multiplier
        self.heuristics = heuristics
        self._validate()

    def ompl_params(self) -> dict[str, Any]:
        return {"radius_multiplier": self.radius_multiplier, "heuristics": self.heuristics}

    def _job(self, state: _Query, start: Cell | None, budget: Budget, seed: int | None, kind: str = "solve") -> Job:
        job = super()._job(state, start, budget, seed, kind)
        count = job.iterations  # None: a time budget alone, which may add samples to the default batch
        return dataclasses.replace(job, iterations=self.default_iterations if count is None else count, open_ended=count is None)


class RRTConnectPlanner(OMPLPlanner):
    """OMPL's RRT-Connect: two trees grown toward each other; fast, not optimising."""

    name = "rrtconnect"
    description = "OMPL RRT-Connect, feasible paths only (not optimising), any-angle; one solve per rover"
    ompl_class = "RRTConnect"

    def __init__(
        self,
        *,
        range: float = 4.0,
        margin: float = 0.05,
        iterations: int | None = None,
        simplify: bool = False,
        processes: int = 1,
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.range = range
        self._validate()

    def ompl_params(self) -> dict[str, Any]:
        return {"range": self.range}


class PRMStarPlanner(OMPLPlanner):
    """OMPL's PRM*: one roadmap per (map, goal), grown in setup for the whole budget, answers every rover.

    The count budget (or ``iterations``) is the number of roadmap milestones.
    Each query joins its start to the roadmap with PRM*'s own connection rule
    and runs OMPL's graph search, without growing the roadmap; queries run in
    order in one worker, so a rover's answer may use earlier rovers' starts.
    """

    name = "prmstar"
    description = "OMPL PRM*, asymptotically optimal (not exact), any-angle; one roadmap in setup serves all rovers"
    ompl_class = "PRMstar"
    count_unit = "milestones"
    default_iterations = 2000

    def __init__(self, *, margin: float = 0.05, iterations: int | None = None, simplify: bool = False) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=1)
        self._validate()

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Query:
        query = super().setup(terrain, goal, budget, seed)
        query.session = ompl_process.open_session()
        try:
            reply = query.session.run(self._job(query, None, budget, seed, kind="roadmap"))
        except BaseException:
            query.session.abandon()
            query.session = None
            raise
        query.expansions = reply.iterations
        return query

    def solve_all(self, state: _Query, starts: list[Cell], budget: Budget, seeds: list[int | None]) -> list[RoverPlan]:
        try:
            return super().solve_all(state, starts, budget, seeds)
        except BaseException:
            if state.session is not None:
                state.session.abandon()
                state.session = None
            raise
        finally:
            state.close()

    def _run(self, state: _Query, jobs: list[Job]) -> list[Reply]:
        assert state.session is not None, "PRM* queries need the roadmap's worker"
        return [
            state.session.run(dataclasses.replace(job, kind="query", seed=None, iterations=None, seconds=None)) for job in jobs
        ]
