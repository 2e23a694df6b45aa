"""The worked plugin in examples/: it conforms, and it keeps its suboptimality bound."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from reference import networkx_costs_to, random_free_cell, random_map

import planners
from planners.testing import parametrize_with_checks
from terrain import Terrain

sys.path.insert(0, str(Path(__file__).parents[1] / "examples" / "weighted-astar"))
from roverbench_weighted_astar import WeightedAStar  # noqa: E402


@parametrize_with_checks([WeightedAStar(weight=2.0)])
def test_plugin_conforms(planner, check):
    check(planner)


@pytest.mark.parametrize("weight", [1.0, 1.5, 3.0])
def test_cost_stays_within_weight_times_the_optimum(weight):
    rng = np.random.default_rng(int(weight * 10))
    planner = WeightedAStar(weight=weight)
    for _ in range(40):
        cost = random_map(rng, max_side=15)
        goal = random_free_cell(rng, cost)
        if goal is None:
            continue
        exact = networkx_costs_to(cost, goal)
        starts = [random_free_cell(rng, cost) for _ in range(3)]
        for rover in planner.plan(Terrain(cost), goal, starts).rovers:
            best = exact[rover.start]
            assert rover.solved == math.isfinite(best)
            if rover.solved:
                assert best - 1e-9 <= rover.cost <= weight * best + 1e-9


def test_weight_below_one_is_refused():
    with pytest.raises(ValueError, match="weight must be >= 1"):
        WeightedAStar(weight=0.5)


def test_registering_the_plugin_class_makes_it_buildable_by_name():
    planners.register("weighted-astar-test", WeightedAStar, replace=True)
    assert planners.make("weighted-astar-test", weight=1.2).weight == 1.2
