"""The conformance suite: small named checks of the Planner contract.

Like scikit-learn's ``check_estimator``, each check is a plain function that
raises AssertionError with a message saying what broke.  Which checks apply
follows from the planner's tags: an ``optimal`` planner must match an exact
optimum computed here with scipy, independently of our kernels; a
``stochastic`` one must be reproducible for a fixed seed and count budget; a
``learned`` one need not prove a goal unreachable.  Every status is checked
against that exact reference too: NO_PATH is a proof, so it is wrong wherever
a path exists.  Small fixture maps miss what only shows at scale, so the
checks also plan on maps of thousands of cells and with dozens of rovers in
one call.

Run them all with ``check_planner(planner)``, or one test per check with
``planners.testing.parametrize_with_checks``.
"""

from __future__ import annotations

import contextlib
import copy
import math
import pickle
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

import terrain
from terrain import Terrain, TerrainError
from terrain.geometry import cell_centre, polyline_blocked, polyline_cost
from terrain.moves import move_graph, path_violation

from .base import PREFIX_MOVES, Planner
from .plan import Budget, Plan, Status
from .seeds import rover_seeds

#: Budget given to stochastic planners, so every check ends and is reproducible.
CHECK_BUDGET = Budget(seconds=5.0, expansions=5000)
#: Count budget of a stochastic planner's rovers when a check plans dozens of them: most still solve the small map.
MANY_ROVERS_BUDGET = Budget(seconds=5.0, expansions=300)
#: Rovers in one call where the checks plan many: well past any small batch a planner might get right by accident.
MANY_ROVERS = 40
#: Relative tolerance between an any-angle rover's reported cost and its path's line integral.
LINE_COST_RTOL = 1e-6


#: Wall-clock seconds one check may take before it fails: far above what every shipped planner needs on a 2-core CI
#: machine, so only a planner that never returns meets it.
CHECK_TIME_LIMIT_S = 300.0


class CheckTimeout(AssertionError):
    """A check whose planner did not return within the check's time limit."""


@dataclass(frozen=True)
class Check:
    name: str
    run: Callable[[Planner], None]

    def __call__(self, planner: Planner, time_limit_s: float | None = CHECK_TIME_LIMIT_S) -> None:
        with _time_limit(time_limit_s):
            self.run(planner)


class PlannerCheckError(AssertionError):
    """One or more conformance checks failed; the message lists them."""


@contextlib.contextmanager
def _time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`CheckTimeout` inside the check once ``seconds`` have passed, so a planner that hangs fails its check.

    A SIGALRM timer, so only in the main thread (elsewhere, and with
    ``seconds=None``, there is no limit). A timer already running there (such
    as pytest-timeout's) is kept: when it is due first, it alone is left to
    fire, and otherwise it is set again, less the time spent, afterwards.
    A compiled loop that never returns to Python is not interrupted.
    """
    if seconds is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    outer, interval = signal.getitimer(signal.ITIMER_REAL)
    if 0 < outer <= seconds:
        yield
        return

    def expire(signum: int, frame: object) -> None:
        raise CheckTimeout(f"the planner did not return within {seconds:g} s")

    handler = signal.signal(signal.SIGALRM, expire)
    started = time.monotonic()
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        try:
            signal.setitimer(signal.ITIMER_REAL, 0)  # our alarm may still fire before this line, hence the inner finally
        finally:
            signal.signal(signal.SIGALRM, handler)
            if outer > 0:
                signal.setitimer(signal.ITIMER_REAL, max(outer - (time.monotonic() - started), 1e-3), interval)


# -- fixtures: small maps with known-reachable queries -------------------------


def check_maps() -> list[Terrain]:
    """The maps the checks plan on: square, non-square, weighted, a 1-row strip."""
    return [
        terrain.make("grid-random-v1", size=16, density=0.2, seed=11),
        terrain.make("grid-random-v1", size=(9, 23), density=0.2, seed=12),
        terrain.make("grid-random-v1", size=(14, 11), density=0.15, cost_range=(1.0, 4.0), seed=13),
        terrain.make("grid-random-v1", size=(1, 12), density=0.0, seed=14),
    ]


def large_maps() -> list[Terrain]:
    """Maps of thousands of cells with obstacles and walled-off pockets, one non-square, one weighted.

    A planner may be right on every small fixture and wrong at scale (a
    fixed-size buffer, a heuristic that only holds nearby): these catch it.
    """
    return [
        terrain.make("grid-random-v1", size=(40, 111), density=0.3, seed=21),
        terrain.make("grid-random-v1", size=64, density=0.25, cost_range=(1.0, 5.0), seed=22),
    ]


def _plannable(planner: Planner, maps: list[Terrain]) -> list[Terrain]:
    """The maps a planner is asked to plan on: a ``uniform_costs`` planner gets the uniform-cost ones only."""
    if "uniform_costs" not in planner.tags:
        return maps
    return [map_ for map_ in maps if np.unique(map_.cost[map_.free]).size == 1]


def _exact_costs(map_: Terrain, goal: tuple[int, int]) -> np.ndarray:
    """Optimal cost from every cell to ``goal``, by scipy on the move graph."""
    from scipy.sparse import csgraph

    h, w = map_.shape
    dist = csgraph.dijkstra(move_graph(map_.cost), directed=True, indices=goal[0] * w + goal[1])
    return dist.reshape(h, w)  # moves are symmetric, so dist from goal = cost to goal


def _queries(map_: Terrain, count: int = 6, seed: int = 0, unreachable: int = 0) -> tuple[tuple[int, int], list[tuple[int, int]]]:
    """A goal in the largest connected region and ``count`` starts that can reach it.

    With ``unreachable``, that many more starts (as many as exist) from the
    other regions are shuffled in, so that a call mixes both kinds.
    """
    from scipy.sparse import csgraph

    _, labels = csgraph.connected_components(move_graph(map_.cost), directed=False)
    labels = labels.reshape(map_.shape)
    free = map_.free
    biggest = np.bincount(labels[free]).argmax()
    cells = np.argwhere(free & (labels == biggest))
    rng = np.random.default_rng(seed)
    picked = cells[rng.choice(len(cells), size=min(len(cells), count + 1), replace=False)]
    goal = (int(picked[0, 0]), int(picked[0, 1]))
    starts = picked[1:]
    if unreachable:
        others = np.argwhere(free & (labels != biggest))
        starts = np.concatenate([starts, others[rng.choice(len(others), size=min(len(others), unreachable), replace=False)]])
        starts = starts[rng.permutation(len(starts))]
    return goal, [(int(r), int(c)) for r, c in starts]


def _plan(planner: Planner, map_: Terrain, goal, starts, seed: int = 0, **options: Any) -> Plan:
    budget = CHECK_BUDGET if "stochastic" in planner.tags else None
    return planner.plan(map_, goal, starts, budget=budget, seed=seed, **options)


def _assert_valid_solution(planner: Planner, map_: Terrain, goal, rover, where: str = "") -> None:
    """``where`` names the query in the message (built once per call by callers checking many rovers)."""
    where = where or f"{planner!r} on {map_!r}, start {rover.start} -> goal {goal}"
    if "any_angle" in planner.tags:
        points = np.asarray(rover.path, dtype=float)
        assert points.ndim == 2 and points.shape[1] == 2 and len(points) >= 1, f"{where}: waypoints have shape {points.shape}"
        assert np.allclose(points[0], cell_centre(rover.start)), f"{where}: path starts at {points[0]}, not the start centre"
        assert np.allclose(points[-1], cell_centre(goal)), f"{where}: path ends at {points[-1]}, not the goal centre"
        bad = polyline_blocked(map_.cost, points)
        assert bad < 0, f"{where}: segment {bad} {points[bad]} -> {points[bad + 1]} touches an obstacle"
        line_cost = polyline_cost(map_.cost, points)  # what the metrics recompute for any-angle paths
        assert math.isclose(rover.cost, line_cost, rel_tol=LINE_COST_RTOL), (
            f"{where}: reported cost {rover.cost} differs from the path's line-integral cost {line_cost}"
        )
        return
    path = np.asarray(rover.path)
    assert np.issubdtype(path.dtype, np.integer), f"{where}: a cell path must be integer, got {path.dtype}"
    problem = path_violation(map_.cost, path)
    assert problem is None, f"{where}: {problem}"
    assert tuple(path[0]) == rover.start, f"{where}: path starts at {tuple(path[0])}"
    assert tuple(path[-1]) == goal, f"{where}: path ends at {tuple(path[-1])}"
    assert math.isclose(rover.cost, terrain.path_cost(map_.cost, path), rel_tol=1e-9), (
        f"{where}: reported cost {rover.cost} differs from the path's cost {terrain.path_cost(map_.cost, path)}"
    )


def _unreachable_statuses(planner: Planner) -> set[Status]:
    """What a rover may report when no path exists: a search planner proves it (NO_PATH); others may just fail."""
    if "learned" in planner.tags:
        return set(Status) - {Status.SOLVED, Status.INVALID}
    if "stochastic" in planner.tags:
        return {Status.NO_PATH, Status.TIMEOUT}
    return {Status.NO_PATH}


def _assert_every_rover(planner: Planner, map_: Terrain, goal, starts: list[tuple[int, int]], plan: Plan) -> None:
    """Each rover of one call: in its slot, a valid path if solved, a status true to the exact reference."""
    assert len(plan) == len(starts), f"{planner!r}: {len(plan)} results for {len(starts)} starts"
    exact = _exact_costs(map_, goal)
    call = f"{planner!r} on {map_!r}"  # reprs are slow: once per call, not per rover
    for k, (rover, start) in enumerate(zip(plan.rovers, starts)):
        where = f"{call}, rover {k} of {len(starts)}, start {start} -> goal {goal}"
        assert rover.start == start, f"{where}: result for {rover.start} in this slot"
        optimum = float(exact[start])
        if rover.solved:
            _assert_valid_solution(planner, map_, goal, rover, where)
        elif rover.status is Status.INVALID:
            raise AssertionError(f"{where}: a valid start reported INVALID")
        elif rover.status is Status.NO_PATH:
            assert not math.isfinite(optimum), f"{where}: false NO_PATH, a path of cost {optimum:.6g} exists"
        if not math.isfinite(optimum):
            assert rover.status in _unreachable_statuses(planner), f"{where}: no path exists, but it reported {rover.status}"


# -- the checks ------------------------------------------------------------------


def check_params(planner: Planner) -> None:
    """Hyperparameters are keyword-only and read back unchanged; cloning works."""
    params = planner.get_params()
    clone = type(planner)(**copy.deepcopy(params))
    assert clone.get_params().keys() == params.keys(), f"{planner!r}: clone has parameters {clone.get_params()}"
    for name, value in params.items():
        assert repr(clone.get_params()[name]) == repr(value), f"{planner!r}: parameter {name} changed on cloning"


def check_valid_paths(planner: Planner) -> None:
    """Every solved path starts and ends right, obeys the move rule, avoids obstacles; no false NO_PATH."""
    for i, map_ in enumerate(_plannable(planner, check_maps())):
        goal, starts = _queries(map_, seed=i)
        _assert_every_rover(planner, map_, goal, starts, _plan(planner, map_, goal, starts))


def check_large_maps(planner: Planner) -> None:
    """On maps of thousands of cells, dozens of rovers, some walled off, get valid and truthful answers.

    A stochastic planner plans two rovers on the first map only, under the
    count budget: each of its rovers is a sampling run.
    """
    maps = _plannable(planner, large_maps())
    if "stochastic" in planner.tags:
        goal, starts = _queries(maps[0], count=2, seed=30)
        _assert_every_rover(planner, maps[0], goal, starts, _plan(planner, maps[0], goal, starts))
        return
    for i, map_ in enumerate(maps):
        goal, starts = _queries(map_, count=MANY_ROVERS - 4, seed=30 + i, unreachable=4)
        _assert_every_rover(planner, map_, goal, starts, _plan(planner, map_, goal, starts))


def check_non_square_map(planner: Planner) -> None:
    """Rows and columns are not mixed up on a map much wider than tall."""
    map_ = terrain.make("grid-random-v1", size=(5, 31), density=0.0, seed=3)
    plan = _plan(planner, map_, (4, 30), [(0, 0), (2, 3)])
    for rover in plan.rovers:
        if rover.solved:
            _assert_valid_solution(planner, map_, (4, 30), rover)
    if "learned" not in planner.tags:
        assert all(r.solved for r in plan.rovers), f"{planner!r}: {plan.statuses} on an empty 5x31 map"


def check_start_is_goal(planner: Planner) -> None:
    """A rover already at the goal is SOLVED with a one-point path of cost 0."""
    map_ = check_maps()[0]
    goal, _ = _queries(map_)
    rover = _plan(planner, map_, goal, goal)[0]
    assert rover.solved, f"{planner!r}: start == goal gave {rover.status}"
    assert len(rover.path) == 1 and rover.cost == 0.0, f"{planner!r}: start == goal gave path {rover.path}, cost {rover.cost}"


def check_bad_queries(planner: Planner) -> None:
    """Bad starts are INVALID per rover; a bad goal or a non-map is a clear error."""
    map_ = check_maps()[0]
    goal, starts = _queries(map_)
    obstacle = tuple(int(v) for v in np.argwhere(~map_.free)[0])
    plan = _plan(planner, map_, goal, [starts[0], obstacle, (-1, 0), (0, map_.shape[1])])
    assert [r.status for r in plan.rovers[1:]] == [Status.INVALID] * 3, f"{planner!r}: bad starts gave {plan.statuses[1:]}"
    for bad_goal in (obstacle, (map_.shape[0], 0)):
        try:
            _plan(planner, map_, bad_goal, starts[0])
        except TerrainError:
            pass
        else:
            raise AssertionError(f"{planner!r}: goal {bad_goal} (obstacle or outside) did not raise")
    try:
        planner.plan(map_.cost, goal, starts[0])  # type: ignore[arg-type]
    except TypeError:
        pass
    else:
        raise AssertionError(f"{planner!r}: a bare array instead of a Terrain did not raise TypeError")


def check_map_untouched(planner: Planner) -> None:
    """Planning leaves the map's arrays exactly as they were (on the weighted map, unless the planner needs uniform costs)."""
    map_ = check_maps()[0 if "uniform_costs" in planner.tags else 2]
    cost, image = map_.cost.copy(), map_.image.copy()
    goal, starts = _queries(map_)
    _plan(planner, map_, goal, starts)
    assert np.array_equal(map_.cost, cost) and np.array_equal(map_.image, image), f"{planner!r} changed the map"


def check_deterministic(planner: Planner) -> None:
    """The same call with the same seed gives the same plan."""
    map_ = check_maps()[0]
    goal, starts = _queries(map_)
    first, second = (_plan(planner, map_, goal, starts, seed=7) for _ in range(2))
    for a, b in zip(first.rovers, second.rovers):
        same = (
            a.status == b.status
            and np.array_equal(a.path, b.path)
            and (a.cost == b.cost or (math.isinf(a.cost) and math.isinf(b.cost)))
        )
        assert same, f"{planner!r}: two runs with seed 7 differ for start {a.start}"


def check_unreachable_goal(planner: Planner) -> None:
    """A walled-in goal is never SOLVED; a search planner must say NO_PATH."""
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[4:9, 4:9] = True
    blocked[5:8, 5:8] = False  # a free pocket at the centre, walled in
    map_ = Terrain.from_obstacles(blocked)
    plan = _plan(planner, map_, (6, 6), [(0, 0), (11, 2)])
    assert set(plan.statuses) <= _unreachable_statuses(planner), f"{planner!r}: a walled-in goal gave {plan.statuses}"


def check_multi_rover(planner: Planner) -> None:
    """Every one of dozens of rovers in one call is valid and, if deterministic, gets what it gets alone.

    Each rover is also compared with itself in the call of the starts in
    reverse order, so that no slot of a call changes an answer.  A ``batched``
    planner's call repeats its shared work (a forward pass), so only its
    first, middle and last rovers are also planned alone.
    """
    map_ = check_maps()[1]
    goal, starts = _queries(map_, count=MANY_ROVERS, seed=5)
    if "stochastic" in planner.tags:
        plan = planner.plan(map_, goal, starts, budget=MANY_ROVERS_BUDGET, seed=0)
        _assert_every_rover(planner, map_, goal, starts, plan)
        return
    together = _plan(planner, map_, goal, starts)
    _assert_every_rover(planner, map_, goal, starts, together)
    k = len(starts)
    reverse = _plan(planner, map_, goal, starts[::-1]).rovers[::-1]
    alone = (0, k // 2, k - 1) if "batched" in planner.tags else range(k)
    for i, (start, rover) in enumerate(zip(starts, together.rovers)):
        others = [("in reverse order", reverse[i])]
        if i in alone:
            others.append(("alone", _plan(planner, map_, goal, [start])[0]))
        for how, other in others:
            same = other.status == rover.status and (not rover.solved or math.isclose(other.cost, rover.cost, rel_tol=1e-9))
            assert same, (
                f"{planner!r}: rover {i} of {k} (start {start}) gave {rover.status}/{rover.cost} in the call, "
                f"{other.status}/{other.cost} {how}"
            )


def check_pickle(planner: Planner) -> None:
    """Planner and Plan survive pickling (worker processes need both)."""
    clone = pickle.loads(pickle.dumps(planner))
    map_ = check_maps()[0]
    goal, starts = _queries(map_)
    plan = pickle.loads(pickle.dumps(_plan(clone, map_, goal, starts, seed=1)))
    original = _plan(planner, map_, goal, starts, seed=1)
    assert plan.statuses == original.statuses, f"{planner!r}: pickled planner gave {plan.statuses}, original {original.statuses}"


def check_optimal_cost(planner: Planner) -> None:
    """An ``optimal`` planner's cost equals the exact optimum (scipy) for every rover.

    On the fixture maps, and for dozens of rovers per call on the large maps.
    """
    queries = [(map_, *_queries(map_, seed=20 + i)) for i, map_ in enumerate(_plannable(planner, check_maps()))]
    queries += [
        (map_, *_queries(map_, count=MANY_ROVERS - 4, seed=40 + i, unreachable=4))
        for i, map_ in enumerate(_plannable(planner, large_maps()))
    ]
    for map_, goal, starts in queries:
        exact = _exact_costs(map_, goal)
        plan = _plan(planner, map_, goal, starts)
        call = f"{planner!r} on {map_!r}"
        for k, rover in enumerate(plan.rovers):
            best = exact[rover.start]
            where = f"{call}, rover {k} of {len(starts)}, start {rover.start}"
            assert rover.solved == math.isfinite(best), f"{where}: {rover.status} where the optimum is {best}"
            assert math.isclose(rover.cost, best, rel_tol=1e-9), f"{where}: cost {rover.cost}, optimum {best}"


#: check_budget's limits: the count per rover, and the seconds per rover with the slack allowed on top.
BUDGET_CHECK_COUNT = 30
BUDGET_CHECK_SECONDS = 0.1
BUDGET_CHECK_SLACK_S = 1.0


def check_budget(planner: Planner) -> None:
    """(Unless tagged ``ignores_budget``) a count budget bounds the work and fixes the plan; a time budget bounds the call.

    Count: with ``Budget(expansions=n)`` no rover and no setup reports more
    than n expansions, and two calls with the same seed give the same plan
    (the reproducible budget of docs/contract.md).  Time: a call of K rovers
    with ``Budget(seconds=s)`` returns, by the wall clock, within the
    (K + 1) x s the contract gives it (each rover s, the shared setup s),
    plus a slack for process start-up and scheduling.  The count calls run
    first, so a planner's one-off start-up (a fork server) is not timed.
    """
    map_ = check_maps()[0]
    goal, starts = _queries(map_, count=2, seed=9)
    count = Budget(expansions=BUDGET_CHECK_COUNT)
    first, again = (planner.plan(map_, goal, starts, budget=count, seed=3) for _ in range(2))
    worst = max(first.setup_expansions, *first.batch.expansions.tolist())
    assert worst <= BUDGET_CHECK_COUNT, (
        f"{planner!r}: reported {worst} expansions under Budget(expansions={BUDGET_CHECK_COUNT}); "
        "honour the count or tag the planner ignores_budget"
    )
    for a, b in zip(first.rovers, again.rovers):
        same = a.status == b.status and a.expansions == b.expansions and np.array_equal(a.path, b.path)
        assert same, f"{planner!r}: two calls with seed 3 and Budget(expansions={BUDGET_CHECK_COUNT}) differ for start {a.start}"
    seconds = Budget(seconds=BUDGET_CHECK_SECONDS)
    started = time.perf_counter()
    planner.plan(map_, goal, starts, budget=seconds, seed=3)
    took = time.perf_counter() - started
    allowed = (len(starts) + 1) * BUDGET_CHECK_SECONDS
    assert took <= allowed + BUDGET_CHECK_SLACK_S, (
        f"{planner!r}: {len(starts)} rovers with Budget(seconds={BUDGET_CHECK_SECONDS:g}) took {took:.2f} s, over the "
        f"{allowed:.2f} s the budget gives (+ {BUDGET_CHECK_SLACK_S:g} s slack); honour it or tag the planner ignores_budget"
    )


def check_path_prefix(planner: Planner) -> None:
    """A ``path_prefix`` planner's prefix of n moves is the first n moves of the path it returns, and ``plan`` times it.

    Checked for 0, 1, 3 and PREFIX_MOVES moves on every fixture map, rovers
    that cannot reach the goal included (their prefix is what their path
    holds: nothing for a search, the cells walked for a rollout).
    """
    for i, map_ in enumerate(_plannable(planner, check_maps())):
        goal, starts = _queries(map_, seed=60 + i, unreachable=2)
        plan = _plan(planner, map_, goal, starts, seed=4, prefix_moves=PREFIX_MOVES)
        assert plan.prefix_seconds is not None and 0.0 <= plan.prefix_seconds < math.inf, (
            f"{planner!r}: Plan.prefix_seconds is {plan.prefix_seconds!r}, not a time"
        )
        budget = CHECK_BUDGET if "stochastic" in planner.tags else Budget()
        state = planner.setup(map_, goal, budget, 4)
        seeds = rover_seeds(4, len(starts))
        for moves in (0, 1, 3, PREFIX_MOVES):
            offsets, cells = planner.solve_prefix(state, np.array(starts, dtype=np.int64), moves, seeds)
            for k, rover in enumerate(plan.rovers):
                got, expected = np.asarray(cells[offsets[k] : offsets[k + 1]]), np.asarray(rover.path)[: moves + 1]
                assert np.array_equal(got, expected), (
                    f"{planner!r} on {map_!r}, start {rover.start}: the prefix of {moves} moves is {got.tolist()}, "
                    f"the path begins {expected.tolist()}"
                )


def check_refuses_weighted_maps(planner: Planner) -> None:
    """A ``uniform_costs`` planner refuses a weighted map with a ValueError that says so, rather than plan it wrongly."""
    map_ = check_maps()[2]
    goal, starts = _queries(map_)
    try:
        _plan(planner, map_, goal, starts)
    except ValueError as error:
        assert "uniform" in str(error), f"{planner!r}: refused a weighted map without saying why: {error}"
    else:
        raise AssertionError(f"{planner!r} is tagged uniform_costs but planned a weighted map")


_ALL = [
    check_params,
    check_valid_paths,
    check_large_maps,
    check_non_square_map,
    check_start_is_goal,
    check_bad_queries,
    check_map_untouched,
    check_deterministic,
    check_unreachable_goal,
    check_multi_rover,
    check_pickle,
]


def planner_checks(planner: Planner) -> list[Check]:
    """The checks that apply to this planner, given its tags."""
    functions = list(_ALL)
    if "optimal" in planner.tags:
        functions.append(check_optimal_cost)
    if "ignores_budget" not in planner.tags:
        functions.append(check_budget)
    if "uniform_costs" in planner.tags:
        functions.append(check_refuses_weighted_maps)
    if "path_prefix" in planner.tags:
        functions.append(check_path_prefix)
    return [Check(f.__name__, f) for f in functions]


def check_planner(planner: Planner, time_limit_s: float | None = CHECK_TIME_LIMIT_S) -> list[str]:
    """Run every applicable check, each within ``time_limit_s``; raise PlannerCheckError listing each failure.

    Returns the names of the checks that ran (all passed).
    """
    if isinstance(planner, type):
        raise TypeError(f"check_planner takes a planner instance; got the class {planner.__name__}: pass {planner.__name__}()")
    if not isinstance(planner, Planner):
        hint = f": planners.make({planner!r}) builds one" if isinstance(planner, str) else ""
        raise TypeError(f"check_planner takes a planners.Planner instance; got {planner!r}{hint}")
    failures = []
    checks = planner_checks(planner)
    for check in checks:
        try:
            check(planner, time_limit_s)
        except Exception as error:  # report every broken promise, not only the first
            failures.append(f"{check.name}: {type(error).__name__}: {error}")
    if failures:
        raise PlannerCheckError(f"{type(planner).__name__} fails {len(failures)} check(s):\n  " + "\n  ".join(failures))
    return [check.name for check in checks]
