"""The Planner contract, the registry, and the conformance suite's power to fail."""

from __future__ import annotations

import pickle
import signal
import time

import networkx as nx
import numpy as np
import pytest
from reference import networkx_graph

import planners
from planners import Budget, Planner, RoverPlan, Status
from planners.checks import check_optimal_cost, check_planner, check_valid_paths
from planners.testing import parametrize_with_checks
from terrain import Terrain, path_cost


@parametrize_with_checks([planners.make("astar"), planners.make("dijkstra")])
def test_builtin_planners_conform(planner, check):
    check(planner)


class StraightLiner(Planner):
    """Broken on purpose: walks straight at the goal, through walls and corners."""

    name = "straight"
    tags = frozenset({"optimal"})

    def solve(self, state, start, budget, seed):
        (r, c), (gr, gc) = start, state.goal
        path = [(r, c)]
        while (r, c) != (gr, gc):
            r += int(np.sign(gr - r))
            c += int(np.sign(gc - c))
            path.append((r, c))
        return RoverPlan(start, Status.SOLVED, np.array(path), float(len(path) - 1))


class Forgetful(Planner):
    """Broken on purpose: a correct A* that drops the last rover's result."""

    name = "forgetful"

    def solve_all(self, state, starts, budget, seeds):
        astar = planners.make("astar")
        return astar.solve_all(astar.setup(state.terrain, state.goal, budget, None), starts, budget, seeds)[:-1]


def test_the_suite_catches_a_planner_that_cuts_through_walls():
    with pytest.raises(planners.PlannerCheckError) as caught:
        check_planner(StraightLiner())
    report = str(caught.value)
    for name in ("check_valid_paths", "check_unreachable_goal", "check_optimal_cost"):
        assert name in report


def test_the_suite_catches_a_planner_that_loses_rovers():
    with pytest.raises(planners.PlannerCheckError, match="check_valid_paths"):
        check_planner(Forgetful())


class Hangs(Planner):
    """Broken on purpose: never returns from a query."""

    name = "hangs"

    def solve(self, state, start, budget, seed):
        while True:
            time.sleep(0.01)


def test_the_suite_fails_a_planner_that_never_returns_instead_of_hanging():
    started = time.monotonic()
    with pytest.raises(planners.PlannerCheckError) as caught:
        check_planner(Hangs(), time_limit_s=0.2)
    assert "check_valid_paths: CheckTimeout: the planner did not return within 0.2 s" in str(caught.value)
    assert time.monotonic() - started < 60  # every check gave up; the generous bound only guards against a hang


def test_the_suite_takes_a_planner_instance():
    with pytest.raises(TypeError, match=r"got the class Forgetful: pass Forgetful\(\)"):
        check_planner(Forgetful)
    with pytest.raises(TypeError, match=r"planners.make\('astar'\) builds one"):
        check_planner("astar")


class FewestSteps(Planner):
    """Legal paths with the fewest moves: optimal on uniform maps only."""

    name = "fewest-steps"
    tags = frozenset({"optimal"})

    def solve(self, state, start, budget, seed):
        graph = networkx_graph(state.terrain.cost)
        try:
            path = np.array(nx.shortest_path(graph, start, state.goal))
        except nx.NetworkXNoPath:
            return RoverPlan(start, Status.NO_PATH)
        return RoverPlan(start, Status.SOLVED, path, path_cost(state.terrain.cost, path))


def test_optimal_check_catches_a_planner_that_ignores_cell_costs():
    with pytest.raises(AssertionError, match="optimum"):
        check_optimal_cost(FewestSteps())
    check_valid_paths(FewestSteps())  # its paths are legal: only optimality is broken


def test_registry_suggests_close_names_and_rejects_unknown_parameters():
    with pytest.raises(planners.UnknownPlannerError, match="did you mean astar"):
        planners.make("astr")
    with pytest.raises(TypeError, match="no parameter 'weight'"):
        planners.make("astar", weight=2)
    infos = planners.available()
    assert {"astar", "dijkstra"} <= set(infos)
    assert "optimal" in infos["astar"].tags and infos["astar"].source == "builtin"


def test_registering_a_class_in_process():
    class Mine(planners.astar.AStarPlanner):
        name = "mine-test"

    planners.register("mine-test", Mine)
    assert isinstance(planners.make("mine-test"), Mine)
    with pytest.raises(ValueError, match="already registered"):
        planners.register("mine-test", Mine)
    with pytest.raises(TypeError, match="not a planners.Planner"):  # refused when registered, not when first made
        planners.register("not-a-planner", dict, replace=True)
    for bad_name in ("", "a,b", "rrt:star", "with space", 3):  # names the command line's planner lists could not hold
        with pytest.raises(ValueError, match="planner name"):
            planners.register(bad_name, Mine)
    with pytest.raises(ValueError, match="must be a 'module:Class' path"):
        planners.register("no-class", "planners.astar")
    assert not {"not-a-planner", "no-class"} & set(planners.available())
    planners.unregister("mine-test")
    assert "mine-test" not in planners.available()
    with pytest.raises(planners.UnknownPlannerError):
        planners.make("mine-test")
    with pytest.raises(TypeError, match="a planner name is a string"):
        planners.make(None)


def test_unregistering_restores_what_a_replacement_shadowed():
    class Shadow(planners.astar.AStarPlanner):
        name = "astar"

    planners.register("astar", Shadow, replace=True)
    assert type(planners.make("astar")) is Shadow
    planners.unregister("astar")
    assert type(planners.make("astar")) is planners.astar.AStarPlanner
    with pytest.raises(ValueError, match="only those can be unregistered"):
        planners.unregister("astar")  # the built-in stays


def test_unknown_tags_are_refused_at_class_definition():
    with pytest.raises(TypeError, match="unknown tags"):

        class Boastful(Planner):
            tags = frozenset({"fastest"})


def test_plan_times_setup_apart_and_keeps_rover_order():
    terrain = Terrain(np.ones((40, 40)))
    starts = [(0, 0), (39, 39), (0, 39)]
    plan = planners.make("dijkstra").plan(terrain, (20, 20), starts)
    assert [r.start for r in plan.rovers] == starts
    assert plan.setup_seconds > 0 and plan.planning_seconds >= 0
    assert plan.setup_expansions == 40 * 40 and all(r.expansions == 0 for r in plan.rovers)
    assert pickle.loads(pickle.dumps(plan)).statuses == plan.statuses


def test_budget_and_seed_validation():
    with pytest.raises(ValueError, match="seconds"):
        Budget(seconds=-1)
    with pytest.raises(ValueError, match="expansions"):
        Budget(expansions=0)
    with pytest.raises(TypeError, match="budget"):
        Budget.coerce("1s")
    assert Budget.coerce(2) == Budget(seconds=2.0)
    with pytest.raises(ValueError, match="seed"):
        planners.make("astar").plan(Terrain(np.ones((3, 3))), (0, 0), (2, 2), seed=-3)


class LateStart(planners.planner_class("dijkstra")):
    """Broken on purpose: claims path prefixes but gives each one from the second cell of the path on."""

    name = "late-start"

    def solve_prefix(self, state, starts, moves, seeds):
        offsets, cells, _ = state.paths.from_starts(starts, moves + 1)
        keep = np.ones(len(cells), dtype=bool)
        keep[offsets[:-1][np.diff(offsets) > 0]] = False  # drop each path's first cell
        return np.concatenate([[0], np.cumsum(np.maximum(np.diff(offsets) - 1, 0))]), cells[keep]


def test_the_prefix_check_catches_a_prefix_that_is_not_the_path_start():
    with pytest.raises(AssertionError, match="the prefix of 0 moves is"):
        planners.checks.check_path_prefix(LateStart())
    assert "check_path_prefix" in [check.name for check in planners.planner_checks(planners.make("dijkstra"))]
    assert "check_path_prefix" not in [check.name for check in planners.planner_checks(planners.make("astar"))]


def test_a_path_prefix_tag_needs_solve_prefix_and_is_timed_apart():
    with pytest.raises(TypeError, match="tagged path_prefix but has no solve_prefix"):
        type("NoPrefix", (Planner,), {"tags": frozenset({"path_prefix"})})
    world = Terrain.from_obstacles(np.zeros((6, 9), dtype=bool))
    timed = planners.make("dijkstra").plan(world, (0, 0), [(5, 8), (3, 3)], prefix_moves=20)
    assert timed.prefix_seconds is not None and timed.prefix_seconds >= 0.0
    assert planners.make("dijkstra").plan(world, (0, 0), [(5, 8)]).prefix_seconds is None  # only when asked
    assert planners.make("astar").plan(world, (0, 0), [(5, 8)], prefix_moves=20).prefix_seconds is None  # whole paths only


def test_the_check_time_limit_leaves_an_outer_timer_and_its_handler_as_they_were():
    from planners.checks import _time_limit

    def outer_handler(signum, frame):
        raise AssertionError("the outer timer fired during the check")

    previous = signal.signal(signal.SIGALRM, outer_handler)
    try:
        signal.setitimer(signal.ITIMER_REAL, 30.0, 2.0)
        with pytest.raises(planners.checks.CheckTimeout):
            with _time_limit(0.05):
                time.sleep(1)
        remaining, interval = signal.getitimer(signal.ITIMER_REAL)
        assert signal.getsignal(signal.SIGALRM) is outer_handler and 25 < remaining < 30 and interval == pytest.approx(2.0)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
