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
* Each solve runs in a fresh worker process (:mod:`planners.ompl_process`):
  OMPL's random generator can be seeded only once per process.  With a count
  budget and a seed, a rover's path is reproducible; a time budget is not.
* Cost: on uniform maps the Euclidean length times the cell cost; on weighted
  maps the line integral of the cell cost along the path, which OMPL then
  minimises (see :mod:`planners.kernels.continuous`).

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

from . import ompl_process
from .base import Planner
from .dijkstra import cost_to_go
from .ompl_process import Job, OMPLUnavailable, Reply, ompl_problem
from .plan import Budget, RoverPlan, Status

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

    tags = frozenset({"any_angle", "stochastic"})
    ompl_class: ClassVar[str] = ""
    #: What one unit of ``Budget.expansions`` (and of ``iterations``) counts.
    count_unit: ClassVar[str] = "iterations"

    def __init__(self, *, margin: float = 0.05, iterations: int = 5000, simplify: bool = False, processes: int = 1) -> None:
        self.margin = margin
        self.iterations = iterations
        self.simplify = simplify
        self.processes = processes

    @classmethod
    def unavailable_reason(cls) -> str:
        """Why this planner cannot run here ('' when it can): read by ``planners.available()``."""
        return ompl_problem()

    def ompl_params(self) -> dict[str, Any]:
        """Settings passed to the OMPL planner's setters (see ``planners.ompl_worker``)."""
        return {}

    # -- validation ------------------------------------------------------------------
    def _validate(self) -> None:
        if isinstance(self.margin, bool) or not (isinstance(self.margin, (int, float)) and 0.0 <= self.margin < 0.5):
            raise ValueError(
                f"{self.name}: margin must be in [0, 0.5) cell widths, so that cell centres stay valid; got {self.margin!r}"
            )
        for name in ("iterations", "processes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{self.name}: {name} must be a positive integer; got {value!r}")
        if not isinstance(self.simplify, bool):
            raise ValueError(f"{self.name}: simplify must be True or False; got {self.simplify!r}")
        for name, value in self.ompl_params().items():
            if isinstance(value, bool):
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{self.name}: {name} must be a positive number; got {value!r}")

    # -- the contract ------------------------------------------------------------------
    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Query:
        self._validate()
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
    def _job(self, state: _Query, start: Cell | None, budget: Budget, seed: int | None, kind: str = "solve") -> Job:
        count = budget.expansions if budget.expansions is not None else (self.iterations if budget.seconds is None else None)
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


def _fresh_seed() -> int:
    """A seed from OS entropy, so that unseeded runs are independent but still seeded explicitly."""
    return int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])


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
        iterations: int = 5000,
        simplify: bool = False,
        processes: int = 1,
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.range = range
        self.goal_bias = goal_bias
        self.rewire_factor = rewire_factor
        self.k_nearest = k_nearest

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

    def __init__(
        self,
        *,
        samples_per_batch: int = 100,
        rewire_factor: float = 1.1,
        margin: float = 0.05,
        iterations: int = 20000,
        simplify: bool = False,
        processes: int = 1,
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.samples_per_batch = samples_per_batch
        self.rewire_factor = rewire_factor

    def ompl_params(self) -> dict[str, Any]:
        return {"samples_per_batch": self.samples_per_batch, "rewire_factor": self.rewire_factor}


class FMTStarPlanner(OMPLPlanner):
    """OMPL's FMT*: a fixed batch of samples, searched outward like Dijkstra with lazy collision checks.

    The count budget (or ``iterations``) is the number of samples.  With a
    time budget alone, FMT* adds samples after a failed pass until the deadline.
    ``heuristics`` orders the search by cost-to-come plus an admissible
    cost-to-go (OMPL's option), which reaches the goal after far fewer cost evaluations.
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
        iterations: int = 5000,
        simplify: bool = False,
        processes: int = 1,
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.radius_multiplier = radius_multiplier
        self.heuristics = heuristics

    def ompl_params(self) -> dict[str, Any]:
        return {"radius_multiplier": self.radius_multiplier, "heuristics": self.heuristics}

    def _job(self, state: _Query, start: Cell | None, budget: Budget, seed: int | None, kind: str = "solve") -> Job:
        job = super()._job(state, start, budget, seed, kind)
        samples = budget.expansions if budget.expansions is not None else self.iterations
        return dataclasses.replace(
            job, iterations=int(samples), open_ended=budget.expansions is None and budget.seconds is not None
        )


class RRTConnectPlanner(OMPLPlanner):
    """OMPL's RRT-Connect: two trees grown toward each other; fast, not optimising."""

    name = "rrtconnect"
    description = "OMPL RRT-Connect, feasible paths only (not optimising), any-angle; one solve per rover"
    ompl_class = "RRTConnect"

    def __init__(
        self, *, range: float = 4.0, margin: float = 0.05, iterations: int = 5000, simplify: bool = False, processes: int = 1
    ) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=processes)
        self.range = range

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

    def __init__(self, *, margin: float = 0.05, iterations: int = 2000, simplify: bool = False) -> None:
        super().__init__(margin=margin, iterations=iterations, simplify=simplify, processes=1)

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
