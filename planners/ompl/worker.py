"""The OMPL side of the OMPL planners: the grid as a continuous space, and the solves.

This module imports ``ompl`` at the top and runs only inside worker processes
(see :mod:`planners.ompl.process`); ``planners`` itself never imports it, so
the toolkit works where OMPL does not.

The space is R^2 over the map, x = col + 0.5 at a cell centre.  A state is
valid when it keeps ``margin`` from the map border and from every obstacle
square.  Motions are not checked by OMPL's discretised checker (which at its
default resolution lets edges cut obstacle corners) but by a MotionValidator
that calls the exact segment test of :mod:`terrain.geometry`: an accepted
motion never touches an obstacle cell, by construction.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from terrain.geometry import polyline_blocked, polyline_cost, segment_cost

from .continuous import motion_clear, point_clear
from .protocol import Job, Reply, error_reply

ou.setLogLevel(ou.LOG_ERROR)

_CLASSES = {
    "RRTstar": og.RRTstar,
    "InformedRRTstar": og.InformedRRTstar,
    "BITstar": og.BITstar,
    "PRMstar": og.PRMstar,
    "FMT": og.FMT,
    "RRTConnect": og.RRTConnect,
}


class ExactMotionValidator(ob.MotionValidator):
    """Accepts a motion only if both end states are clear and the straight segment touches no obstacle square.

    The end states are tested too because RRT-style planners never ask for the
    validity of the states they steer to, and path shortcutting makes new
    states: the motion check is the only one they get.
    """

    def __init__(self, si: ob.SpaceInformation, cost: np.ndarray, margin: float) -> None:
        super().__init__(si)
        self.cost = cost
        self.margin = margin
        self.checks = 0

    def checkMotion(self, a: ob.State, b: ob.State) -> bool:  # noqa: N802 (OMPL's name)
        self.checks += 1
        return motion_clear(self.cost, a[0], a[1], b[0], b[1], self.margin)


class ClearanceChecker:
    """State validity as a plain callable: the point keeps ``margin`` from obstacles and the border."""

    def __init__(self, cost: np.ndarray, margin: float) -> None:
        self.cost = cost
        self.margin = margin
        self.checks = 0

    def __call__(self, state: ob.State) -> bool:
        self.checks += 1
        return point_clear(self.cost, state[0], state[1], self.margin)


class CostIntegralObjective(ob.OptimizationObjective):
    """The reported cost on weighted maps: the line integral of the cell cost along each motion.

    Its heuristic, length times the cheapest cell cost, never overestimates.
    On uniform maps the C++ path-length objective has the same minimiser and
    is used instead, since every Python callback costs time.
    """

    def __init__(self, si: ob.SpaceInformation, cost: np.ndarray) -> None:
        super().__init__(si)
        self.cost = cost
        self.cheapest = float(cost[np.isfinite(cost)].min())

    def motionCost(self, a: ob.State, b: ob.State) -> ob.Cost:  # noqa: N802 (OMPL's name)
        return ob.Cost(segment_cost(self.cost, a[0], a[1], b[0], b[1]))

    def motionCostHeuristic(self, a: ob.State, b: ob.State) -> ob.Cost:  # noqa: N802
        return ob.Cost(self.cheapest * math.hypot(a[0] - b[0], a[1] - b[1]))

    def stateCost(self, state: ob.State) -> ob.Cost:  # noqa: N802
        return ob.Cost(0.0)


class GridSpace:
    """SpaceInformation over one map, with the exact motion validator installed."""

    def __init__(self, cost: np.ndarray, margin: float) -> None:
        h, w = cost.shape
        self.cost = cost
        self.space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, 0.0)
        bounds.setHigh(0, float(w))
        bounds.setLow(1, 0.0)
        bounds.setHigh(1, float(h))
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        self.checker = ClearanceChecker(cost, margin)
        self.si.setStateValidityChecker(self.checker)
        self.validator = ExactMotionValidator(self.si, cost, margin)
        self.si.setMotionValidator(self.validator)
        self.si.setup()
        free = cost[np.isfinite(cost)]
        self.uniform = bool(free.min() == free.max())

    def objective(self, finite: bool = False) -> ob.OptimizationObjective:
        """Path length on uniform maps; on weighted maps the line integral, ``finite`` through obstacles if asked.

        FMT* (``finite``) uses the motion cost as the distance of its
        neighbour searches (OMPL's ``FMT::distanceFunction``), and its GNAT
        prunes by the triangle inequality: an infinite cost for a blocked
        segment leaves every neighbourhood empty, so no query is ever solved.
        With obstacle cells costed as the dearest free cell, the cost of a
        segment is finite, within [cheapest, dearest] x its length (a metric
        up to that factor), and exactly the line integral on every motion the
        exact validator accepts: FMT* checks a connection before it joins the
        tree, so the paths and their costs are unchanged.
        """
        if self.uniform:
            return ob.PathLengthOptimizationObjective(self.si)
        if finite:
            free = self.cost[np.isfinite(self.cost)]
            return CostIntegralObjective(self.si, np.where(np.isfinite(self.cost), self.cost, free.max()))
        return CostIntegralObjective(self.si, self.cost)

    def state(self, point: tuple[float, float]) -> ob.State:
        state = self.space.allocState()
        state[0], state[1] = float(point[0]), float(point[1])
        return state

    def problem(self, start: tuple[float, float], goal: tuple[float, float], finite: bool = False) -> ob.ProblemDefinition:
        pdef = ob.ProblemDefinition(self.si)
        pdef.setStartAndGoalStates(self.state(start), self.state(goal))
        pdef.setOptimizationObjective(self.objective(finite))
        return pdef

    @property
    def counters(self) -> dict[str, int]:
        return {"state_checks": self.checker.checks, "motion_checks": self.validator.checks}


# -- planners ---------------------------------------------------------------------

_SETTERS = {
    "range": "setRange",
    "goal_bias": "setGoalBias",
    "rewire_factor": "setRewireFactor",
    "k_nearest": "setKNearest",
    "heuristics": "setHeuristics",
    "samples_per_batch": "setSamplesPerBatch",
    "radius_multiplier": "setRadiusMultiplier",
}


def make_planner(grid: GridSpace, job: Job) -> Any:
    """The OMPL planner named by the job, with its hyperparameters applied."""
    planner = _CLASSES[job.ompl_class](grid.si)
    for name, value in job.ompl_params.items():
        getattr(planner, _SETTERS[name])(value)
    if job.ompl_class == "FMT":
        planner.setNumSamples(int(job.iterations))
        planner.setFreeSpaceVolume(float(np.isfinite(grid.cost).sum()))
        planner.setExtendedFMT(job.open_ended)
    return planner


def termination(planner: Any, job: Job) -> tuple[ob.PlannerTerminationCondition, Callable[[], int]]:
    """Stop at the job's deadline (a wall clock shared with the parent) or after its iteration count.

    Returns the condition and a counter of iterations in the count budget's
    unit: OMPL's own counter where the planner has one (RRT*, BIT*: iterations;
    PRM*: milestones), else the number of times the planner evaluated the
    condition, which RRT-Connect does once per iteration.  FMT* is budgeted by
    its sample count instead, set on the planner.
    """
    conditions = []
    if job.deadline is not None:
        conditions.append(ob.timedPlannerTerminationCondition(max(1e-6, job.deadline - time.monotonic())))
    limit = math.inf if job.iterations is None else int(job.iterations)
    native = getattr(planner, "numIterations", None) or getattr(planner, "milestoneCount", None)
    if job.ompl_class == "FMT":
        counter = lambda: int(job.iterations)  # noqa: E731
    elif native is not None:
        counter = native
        if job.iterations is not None:
            conditions.append(ob.PlannerTerminationCondition(lambda: native() >= limit))
    else:
        calls = [0]

        def counter() -> int:
            return max(0, calls[0] - 1)  # the last evaluation ends the loop

        def counted() -> bool:
            calls[0] += 1
            return calls[0] > limit

        conditions.append(ob.PlannerTerminationCondition(counted))
    if not conditions:  # FMT* without a deadline stops by itself once its samples are used
        return ob.plannerNonTerminatingCondition(), counter
    ptc = conditions[0] if len(conditions) == 1 else ob.plannerOrTerminationCondition(*conditions)
    return ptc, counter


def run_planner(grid: GridSpace, pdef: ob.ProblemDefinition, job: Job) -> int:
    """Build the job's planner on ``pdef``, solve until its termination condition; returns its count."""
    planner = make_planner(grid, job)
    planner.setProblemDefinition(pdef)
    planner.setup()
    ptc, counter = termination(planner, job)
    planner.solve(ptc)
    return counter()


def _waypoints(path: Any) -> np.ndarray:
    return np.array([(path.getState(i)[0], path.getState(i)[1]) for i in range(path.getStateCount())], dtype=np.float64)


def _ends_at(points: np.ndarray, start: tuple[float, float], goal: tuple[float, float]) -> bool:
    return len(points) >= 2 and np.array_equal(points[0], start) and np.array_equal(points[-1], goal)


def _simplified(grid: GridSpace, path: Any, raw: np.ndarray) -> tuple[np.ndarray, bool]:
    """OMPL's shortcutting, kept only if the exact tests pass (segments and margins) and the path got no dearer."""
    simplifier = og.PathSimplifier(grid.si)
    simplifier.ropeShortcutPath(path)
    simplifier.reduceVertices(path)
    points = _waypoints(path)
    ok = (
        _ends_at(points, tuple(raw[0]), tuple(raw[-1]))
        and polyline_blocked(grid.cost, points) < 0
        and all(point_clear(grid.cost, x, y, grid.checker.margin) for x, y in points)
        and polyline_cost(grid.cost, points) <= polyline_cost(grid.cost, raw)
    )
    return (points, True) if ok else (raw, False)


def _outcome(
    grid: GridSpace, pdef: ob.ProblemDefinition, job: Job, start, goal, accept_zero_gap: bool
) -> tuple[str, np.ndarray, bool]:
    """('exact' | 'approximate' | 'none', waypoints, simplified) for a finished solve."""
    if not pdef.hasSolution():
        return "none", np.empty((0, 2)), False
    path = pdef.getSolutionPath()
    points = _waypoints(path)
    exact = pdef.hasExactSolution() or (accept_zero_gap and pdef.getSolutionDifference() == 0.0)
    if not (exact and _ends_at(points, start, goal)):
        return "approximate", points, False
    if job.simplify:
        points, simplified = _simplified(grid, path, points)
        return "exact", points, simplified
    return "exact", points, False


# -- requests -----------------------------------------------------------------------


class Session:
    """What one worker keeps between requests: the space and, for PRM*, the roadmap."""

    def __init__(self) -> None:
        self.grid: GridSpace | None = None
        self.roadmap: Any = None
        self.roadmap_job: Job | None = None

    def handle(self, job: Job) -> Reply:
        if job.seed is not None:
            ou.RNG.setSeed(int(job.seed) + 1)  # OMPL treats 0 as unset
        if job.kind == "solve":
            return self.solve(job)
        if job.kind == "roadmap":
            return self.build_roadmap(job)
        if job.kind == "query":
            return self.query(job)
        if job.kind == "rates":
            return measure_rates(job)
        raise ValueError(f"unknown OMPL job kind {job.kind!r}")

    def solve(self, job: Job) -> Reply:
        """One single-query solve from a fresh planner."""
        grid = GridSpace(job.cost, job.margin)
        pdef = grid.problem(job.start, job.goal, finite=job.ompl_class == "FMT")
        started = time.perf_counter()
        count = run_planner(grid, pdef, job)
        outcome, points, simplified = _outcome(grid, pdef, job, job.start, job.goal, accept_zero_gap=False)
        seconds = time.perf_counter() - started
        return Reply(outcome, points, count, seconds, simplified, **grid.counters)

    def build_roadmap(self, job: Job) -> Reply:
        """Grow a PRM* roadmap (with the goal in it) for the budget; later queries reuse it."""
        self.grid = GridSpace(job.cost, job.margin)
        self.roadmap = make_planner(self.grid, job)
        self.roadmap.setProblemDefinition(self.grid.problem(job.goal, job.goal))
        self.roadmap.setup()
        self.roadmap_job = job
        ptc, counter = termination(self.roadmap, job)
        started = time.perf_counter()
        self.roadmap.growRoadmapPtc(ptc)
        seconds = time.perf_counter() - started
        return Reply("none", np.empty((0, 2)), counter(), seconds, False, **self.grid.counters)

    def query(self, job: Job) -> Reply:
        """Answer one start from the roadmap without growing it.

        The start and the goal join the roadmap as milestones (PRM*'s
        k-nearest connections), then OMPL's graph search runs; with an
        already-expired termination condition PRM labels the result
        approximate, so it counts as exact only when it reaches the goal
        itself (solution difference 0).
        """
        if self.roadmap is None or self.grid is None:
            raise ValueError("a PRM* query needs a roadmap: send a 'roadmap' job first")
        self.roadmap.clearQuery()
        pdef = self.grid.problem(job.start, self.roadmap_job.goal)
        self.roadmap.setProblemDefinition(pdef)
        before, milestones = self.grid.counters, self.roadmap.milestoneCount()
        started = time.perf_counter()
        self.roadmap.solve(ob.plannerAlwaysTerminatingCondition())
        outcome, points, simplified = _outcome(self.grid, pdef, job, job.start, self.roadmap_job.goal, accept_zero_gap=True)
        seconds = time.perf_counter() - started
        used = {k: v - before[k] for k, v in self.grid.counters.items()}
        # the query's own milestones (its start and goal joining): the roadmap's are the setup's expansions
        return Reply(outcome, points, self.roadmap.milestoneCount() - milestones, seconds, simplified, **used)


class _TimedValidator(ExactMotionValidator):
    """The exact motion validator, also adding up the time spent inside it (for ``measure_rates``)."""

    def __init__(self, si: ob.SpaceInformation, cost: np.ndarray, margin: float) -> None:
        super().__init__(si, cost, margin)
        self.seconds = 0.0

    def checkMotion(self, a: ob.State, b: ob.State) -> bool:  # noqa: N802
        started = time.perf_counter()
        valid = super().checkMotion(a, b)
        self.seconds += time.perf_counter() - started
        return valid


def measure_rates(job: Job) -> Reply:
    """How fast the validity and cost callbacks are, called from OMPL's C++ as planners call them.

    State checks: OMPL's own sample-and-check loop (``probabilityOfValidState``).
    Motion checks: an RRT* solve of the job's query for ``iterations``
    iterations, with the time spent inside the motion-check callback added up
    (the C++-to-Python call itself is outside that share).  Cost evaluations:
    OMPL sums the line-integral objective along a random polyline on a
    weighted copy of the map.
    """
    grid = GridSpace(job.cost, job.margin)
    count = int(job.iterations)
    started = time.perf_counter()
    grid.si.probabilityOfValidState(count)
    state_rate = grid.checker.checks / (time.perf_counter() - started)
    timed = _TimedValidator(grid.si, job.cost, job.margin)
    grid.si.setMotionValidator(timed)
    grid.si.setup()
    pdef = grid.problem(job.start, job.goal)
    started = time.perf_counter()
    iterations = run_planner(grid, pdef, job)
    solve_seconds = time.perf_counter() - started
    h, w = job.cost.shape
    rng = np.random.default_rng(job.seed)
    weighted = np.where(np.isfinite(job.cost), rng.uniform(1.0, 4.0, size=job.cost.shape), np.inf)
    path = og.PathGeometric(grid.si)
    for point in rng.uniform((0.0, 0.0), (w, h), size=(count, 2)):
        path.append(grid.state(point))
    objective = CostIntegralObjective(grid.si, weighted)
    started = time.perf_counter()
    path.cost(objective)
    cost_rate = (count - 1) / (time.perf_counter() - started)
    rates = {
        "state_checks_per_s": state_rate,
        "iterations_per_s": iterations / solve_seconds,
        "motion_checks_per_s": timed.checks / solve_seconds,
        "motion_check_us": 1e6 * timed.seconds / max(1, timed.checks),
        "motion_check_share": timed.seconds / solve_seconds,
        "cost_evaluations_per_s": cost_rate,
    }
    return Reply("none", np.empty((0, 2)), iterations, solve_seconds, False, rates=rates, **grid.counters)


def serve(inbox: Any, outbox: Any) -> None:
    """Answer jobs until the parent sends None or goes away."""
    session = Session()
    while True:
        try:
            job = inbox.recv()
        except EOFError:
            return
        if job is None:
            return
        try:
            reply = session.handle(job)
        except Exception as error:  # the parent re-raises it with the worker's message
            reply = error_reply(f"{type(error).__name__}: {error}")
        outbox.send(reply)


def _warm_kernels() -> None:
    """Load the compiled kernels once in the forkserver, so forked workers start hot."""
    cost = np.ones((2, 2))
    point_clear(cost, 1.0, 1.0, 0.1)
    motion_clear(cost, 0.5, 0.5, 1.5, 1.5, 0.1)
    segment_cost(cost, 0.5, 0.5, 1.5, 1.5)


_warm_kernels()
