"""check_planner catches the wrong planners the first suite let through (issue #15).

Each planner below is a real one with its answer corrupted in one way that
only shows at scale, with obstacles, late in a call or in the reported cost;
the suite must name what is wrong.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import planners
from planners import Plan, RoverBatch, RoverPlan, Status
from planners.astar import AStarPlanner
from planners.checks import check_planner, large_maps
from planners.dijkstra import DijkstraPlanner
from planners.theta_star import ThetaStarPlanner
from terrain import ACTION_DELTAS, Terrain
from terrain.moves import move_allowed, path_cost


def detour(cost: np.ndarray, rover: RoverPlan) -> RoverPlan:
    """The rover with a legal step to a neighbour and back first: a valid path that costs more."""
    r, c = rover.path[0].tolist()
    action = next(a for a in range(len(ACTION_DELTAS)) if move_allowed(cost, r, c, a))
    dr, dc = ACTION_DELTAS[action].tolist()
    longer = np.concatenate([[(r, c), (r + dr, c + dc)], rover.path])
    return dataclasses.replace(rover, path=longer, cost=path_cost(cost, longer))


class Corrupted:
    """Plans as the real planner it is mixed into, then passes rover k of the call through ``corrupt(terrain, k, rover)``."""

    def plan(self, terrain: Terrain, goal, starts, budget=None, seed=None, **timing) -> Plan:
        plan = super().plan(terrain, goal, starts, budget, seed, **timing)
        rovers = [self.corrupt(terrain, k, rover) for k, rover in enumerate(plan.rovers)]
        return dataclasses.replace(plan, batch=RoverBatch.from_rovers(rovers, plan.any_angle))


class DetoursOnLargeMaps(Corrupted, DijkstraPlanner):
    """(a) Optimal on maps of at most 400 cells, a detour on larger ones."""

    def corrupt(self, terrain: Terrain, k: int, rover: RoverPlan) -> RoverPlan:
        return detour(terrain.cost, rover) if rover.solved and terrain.cost.size > 400 else rover


class GivesUpOnLargeMaps(Corrupted, AStarPlanner):
    """(a) Untagged, so free to be suboptimal, but it claims NO_PATH on every map over 400 cells."""

    tags = frozenset()

    def corrupt(self, terrain: Terrain, k: int, rover: RoverPlan) -> RoverPlan:
        if rover.solved and len(rover.path) > 1 and terrain.cost.size > 400:
            return RoverPlan(rover.start, Status.NO_PATH)
        return rover


class GivesUpNearObstacles(Corrupted, AStarPlanner):
    """(b) Untagged; claims NO_PATH for every rover that has to move on a map with obstacles."""

    tags = frozenset()

    def corrupt(self, terrain: Terrain, k: int, rover: RoverPlan) -> RoverPlan:
        if rover.solved and len(rover.path) > 1 and not terrain.free.all():
            return RoverPlan(rover.start, Status.NO_PATH)
        return rover


class SuboptimalFromTheSeventhRover(Corrupted, DijkstraPlanner):
    """(c) Optimal for the first six rovers of a call, a detour for every later one."""

    def corrupt(self, terrain: Terrain, k: int, rover: RoverPlan) -> RoverPlan:
        return detour(terrain.cost, rover) if rover.solved and k >= 6 else rover


class UntaggedSuboptimalFromTheSeventhRover(SuboptimalFromTheSeventhRover):
    """(c) The same, promising nothing: only a rover's answer alone says it is wrong."""

    tags = frozenset()


class TenfoldCost(Corrupted, ThetaStarPlanner):
    """(d) Any-angle; reports ten times its path's line-integral cost (still above the old lower bound)."""

    def corrupt(self, terrain: Terrain, k: int, rover: RoverPlan) -> RoverPlan:
        return dataclasses.replace(rover, cost=10 * rover.cost) if rover.solved else rover


class ClaimsUniformCostsOnly(AStarPlanner):
    """Tagged uniform_costs, yet plans weighted maps: the tag would hide them from the suite for nothing."""

    tags = AStarPlanner.tags | {"uniform_costs"}


def failures(planner: planners.Planner) -> str:
    with pytest.raises(planners.PlannerCheckError) as caught:
        check_planner(planner)
    return str(caught.value)


@pytest.mark.parametrize(
    ("planner", "check", "what"),
    [
        (DetoursOnLargeMaps(), "check_optimal_cost", r"Terrain\(40x111, .*: cost [\d.]+, optimum"),
        (GivesUpOnLargeMaps(), "check_large_maps", r"Terrain\(40x111, .*: false NO_PATH"),
    ],
    ids=["suboptimal", "false-no-path"],
)
def test_a_planner_wrong_only_on_maps_over_400_cells_is_caught(planner, check, what):
    assert all(map_.cost.size > 4000 for map_ in large_maps())
    report = failures(planner)
    assert f"{check}: AssertionError" in report
    assert re.search(what, report), report
    assert "check_valid_paths" not in report  # right on the small fixtures: only the large maps show it


def test_a_false_no_path_from_an_untagged_planner_is_caught():
    report = failures(GivesUpNearObstacles())
    for check in ("check_valid_paths", "check_large_maps", "check_multi_rover"):
        assert re.search(rf"{check}: AssertionError: .*: false NO_PATH, a path of cost [\d.]+ exists", report), report
    assert "check_unreachable_goal" not in report  # its NO_PATH there is true


@pytest.mark.parametrize("planner", [SuboptimalFromTheSeventhRover(), UntaggedSuboptimalFromTheSeventhRover()])
def test_a_planner_suboptimal_from_the_seventh_rover_of_a_call_is_caught(planner):
    report = failures(planner)
    assert re.search(r"check_multi_rover: AssertionError: .*: rover \d+ of 40 .* in the call", report), report
    if "optimal" in planner.tags:
        assert "check_optimal_cost: AssertionError" in report, report


def test_an_any_angle_planner_reporting_ten_times_its_cost_is_caught():
    report = failures(TenfoldCost())
    assert "check_valid_paths: AssertionError" in report, report
    assert "differs from the path's line-integral cost" in report, report


def test_a_uniform_costs_tag_must_be_earned_by_refusing_weighted_maps():
    report = failures(ClaimsUniformCostsOnly())
    assert "check_refuses_weighted_maps: AssertionError" in report and "planned a weighted map" in report, report


@pytest.mark.parametrize("planner", [DijkstraPlanner(), AStarPlanner(), ThetaStarPlanner()])
def test_the_real_planners_pass(planner):
    assert {"check_large_maps", "check_multi_rover", "check_valid_paths"} <= set(check_planner(planner))
