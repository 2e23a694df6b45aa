"""The harness's judges: path checks and costs, query sampling and the cluster bootstrap, against plain references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import legal_moves, networkx_costs_to, random_map

import planners
import terrain
from compare.results.metrics import (
    MapContext,
    illegal_moves,
    length_and_turning,
    optimum_flags,
    polyline_clearance,
    score_rover,
)
from compare.results.stats import cluster_geometric_mean, cluster_mean, cluster_median, resample_weights
from compare.suites.queries import Sampling, sample_queries
from planners import RoverPlan, Status
from planners.dijkstra import cost_to_go
from terrain import largest_region, path_cost, path_violation
from terrain.geometry import polyline_cost, segment_cost
from terrain.moves import OPTIMAL_RTOL, at_optimum, below_optimum


def _reference_illegal(cost: np.ndarray, path: np.ndarray) -> int:
    h, w = cost.shape

    def free(r: int, c: int) -> bool:
        return 0 <= r < h and 0 <= c < w and math.isfinite(cost[r, c])

    bad = 0 if free(*path[0]) else 1
    for (r, c), (nr, nc) in zip(path[:-1].tolist(), path[1:].tolist()):
        if not free(nr, nc):
            bad += 1
        elif free(r, c) and (nr, nc) not in {v for v, _ in legal_moves(cost, r, c)}:
            bad += 1
        elif not free(r, c) and (abs(nr - r) > 1 or abs(nc - c) > 1 or (nr, nc) == (r, c)):
            bad += 1
    return bad


def test_illegal_moves_agree_with_the_rule_and_a_plain_count() -> None:
    rng = np.random.default_rng(0)
    steps = np.array([(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1), (0, 0), (2, 0)])
    checked = 0
    for _ in range(300):
        cost = random_map(rng, max_side=12)
        start = rng.integers(0, cost.shape, size=2)
        walk = np.cumsum(np.vstack([start, steps[rng.choice(len(steps), size=int(rng.integers(0, 10)), p=[0.115] * 8 + [0.04] * 2)]]), axis=0)
        count = int(illegal_moves(cost, walk.astype(np.int64)))
        assert count == _reference_illegal(cost, walk)
        assert (count == 0) == (path_violation(cost, walk) is None)
        checked += count == 0
    assert 20 < checked < 300  # both legal and illegal walks were tried


def _sampled_integral(cost: np.ndarray, points: np.ndarray, steps: int = 20000) -> float:
    total = 0.0
    for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
        t = (np.arange(steps) + 0.5) / steps
        total += math.hypot(x1 - x0, y1 - y0) * float(cost[(y0 + t * (y1 - y0)).astype(int), (x0 + t * (x1 - x0)).astype(int)].mean())
    return total


def test_line_integral_is_the_move_rule_on_grid_steps_and_a_fine_sum_elsewhere() -> None:
    rng = np.random.default_rng(1)
    world = terrain.make("grid-random-v1", size=(20, 27), density=0.2, cost_range=(1.0, 5.0), seed=3)
    field = cost_to_go(world, (4, 6))
    for start in np.argwhere(field.reachable)[:40]:
        cells = field.path_from(tuple(start))
        points = cells[:, ::-1] + 0.5
        assert math.isclose(polyline_cost(world.cost, points.astype(float)), path_cost(world.cost, cells), rel_tol=1e-12)
    finite = np.where(np.isfinite(world.cost), world.cost, 1.0)
    for _ in range(50):
        points = rng.uniform(0.0, [27.0, 20.0], size=(int(rng.integers(2, 5)), 2))
        assert math.isclose(polyline_cost(finite, points), _sampled_integral(finite, points), rel_tol=2e-3)
    uniform = np.full((5, 5), 3.0)
    assert math.isclose(segment_cost(uniform, 0.2, 0.3, 4.1, 3.9), 3.0 * math.hypot(3.9, 3.6), rel_tol=1e-12)
    strip = np.array([[1.0, 5.0], [1.0, 5.0]])
    assert segment_cost(strip, 1.0, 0.0, 1.0, 2.0) == pytest.approx(2 * 3.0)  # along the shared edge: the mean


def test_waypoint_costs_agree_with_theta_star_own_account() -> None:
    world = terrain.make("grid-random-v1", size=24, density=0.2, cost_range=(1.0, 4.0), seed=8)
    region = np.argwhere(largest_region(world.free))
    goal, starts = tuple(region[0]), region[5::37]
    plan = planners.make("theta_star").plan(world, goal, starts)
    context = MapContext.of(world)
    solved = 0
    for rover, start in zip(plan.rovers, starts):
        assert rover.status is Status.SOLVED
        scored = score_rover(context, rover, goal, float(cost_to_go(world, goal).cost[tuple(start)]), any_angle=True)
        assert scored.success and math.isclose(scored.cost, rover.cost, rel_tol=1e-9)
        solved += 1
    assert solved >= 5


def test_score_rover_judges_paths_on_the_ground_truth() -> None:
    cost = np.ones((4, 4))
    cost[1, 1] = np.inf
    context = MapContext.of(terrain.Terrain(cost))
    corner_cut = np.array([[0, 1], [1, 2], [2, 2], [2, 1]])  # (0,1) -> (1,2) passes (1,1)'s corner
    optimum = path_cost(cost, np.array([[0, 1], [0, 2], [1, 2], [2, 2], [2, 1]]))
    bad = score_rover(context, RoverPlan((0, 1), Status.SOLVED, corner_cut, 1.0), (2, 1), optimum, any_angle=False)
    assert (bad.success, bad.valid, bad.collisions, bad.cost) == (False, False, 1, None) and "corner" in bad.message
    good_path = np.array([[0, 1], [0, 2], [1, 2], [2, 2], [2, 1]])
    good = score_rover(context, RoverPlan((0, 1), Status.SOLVED, good_path, 0.0), (2, 1), optimum, any_angle=False)
    assert good.success and good.optimal and good.ratio == pytest.approx(1.0)
    assert good.length_cells == pytest.approx(4.0) and good.smoothness == pytest.approx(math.pi)  # two right-angle turns
    assert good.clearance == pytest.approx(1.0)  # every cell touches the obstacle's side
    short = score_rover(context, RoverPlan((0, 1), Status.SOLVED, good_path[:-1], 0.0), (2, 1), optimum, any_angle=False)
    assert not short.success and short.valid is False and "ends at" in short.message
    floats = score_rover(context, RoverPlan((0, 1), Status.SOLVED, good_path.astype(float), 0.0), (2, 1), optimum, any_angle=False)
    assert not floats.success and "integers" in floats.message
    through = np.array([[1.5, 0.5], [1.5, 2.5]])  # (x, y): straight through the obstacle cell (1, 1)
    hit = score_rover(context, RoverPlan((0, 1), Status.SOLVED, through, 2.0), (2, 1), optimum, any_angle=True)
    assert hit.collisions == 1 and not hit.success
    failed = score_rover(context, RoverPlan((0, 1), Status.COLLISION, corner_cut, message="hit a wall"), (2, 1), optimum, any_angle=False)
    assert failed.status == "collision" and failed.collisions == 1 and "hit a wall" in failed.message


def _shorter(scored, optimum: float) -> bool:
    """Whether a scored rover counts as shorter than the optimum, derived as the summary and the exports derive it."""
    cost = np.nan if scored.cost is None else scored.cost
    return bool(optimum_flags(np.array([scored.success]), np.array([cost]), np.array([optimum]))[1][0])


def test_an_any_angle_path_below_the_grid_optimum_is_shorter_not_optimal() -> None:
    cost = np.ones((3, 4))
    context = MapContext.of(terrain.Terrain(cost))
    start, goal = (0, 0), (1, 2)
    optimum = 1.0 + math.sqrt(2.0)  # one diagonal and one straight move
    cells = np.array([[0, 0], [1, 1], [1, 2]])
    grid = score_rover(context, RoverPlan(start, Status.SOLVED, cells, optimum), goal, optimum, any_angle=False)
    assert grid.optimal and not _shorter(grid, optimum)
    line = np.array([[0.5, 0.5], [2.5, 1.5]])  # straight from centre to centre: sqrt(5) < 1 + sqrt(2)
    direct = score_rover(context, RoverPlan(start, Status.SOLVED, line, math.sqrt(5.0)), goal, optimum, any_angle=True)
    assert direct.success and _shorter(direct, optimum) and not direct.optimal and direct.cost == pytest.approx(math.sqrt(5.0))
    bent = np.array([[0.5, 0.5], [1.5, 1.5], [2.5, 1.5]])  # the grid path as waypoints: at the optimum, not below
    along = score_rover(context, RoverPlan(start, Status.SOLVED, bent, optimum), goal, optimum, any_angle=True)
    assert along.optimal and not _shorter(along, optimum)
    failed = score_rover(context, RoverPlan(start, Status.TIMEOUT, line), goal, optimum, any_angle=True)
    assert not _shorter(failed, optimum) and not failed.optimal  # a path counts only when it succeeded


def test_optimal_means_equal_up_to_rounding_either_way() -> None:
    optimum = 40.0
    costs = np.array([optimum, optimum * (1 + 0.5 * OPTIMAL_RTOL), optimum * (1 - 0.5 * OPTIMAL_RTOL),
                      optimum * (1 + 3 * OPTIMAL_RTOL), optimum * (1 - 3 * OPTIMAL_RTOL), np.nan, np.inf])  # fmt: skip
    optima = np.full(len(costs), optimum)
    assert at_optimum(costs, optima).tolist() == [True, True, True, False, False, False, False]
    assert below_optimum(costs, optima).tolist() == [False, False, False, False, True, False, False]
    assert not at_optimum(np.array([5.0]), np.array([np.inf])).any()  # an unreachable optimum matches nothing
    assert at_optimum(np.array([0.0]), np.array([0.0])).all()  # a start on its goal


def test_clearance_and_turning_against_brute_force() -> None:
    rng = np.random.default_rng(4)
    world = terrain.make("grid-random-v1", size=15, density=0.15, seed=5)
    context = MapContext.of(world)
    obstacles = np.argwhere(~world.free)
    for _ in range(20):
        points = rng.uniform(0.0, 15.0, size=(3, 2))
        samples = [points[i] + t * (points[i + 1] - points[i]) for i in range(2) for t in np.linspace(0, 1, 400)]
        cells = {(int(y), int(x)) for x, y in samples}
        brute = min(float(np.hypot(*(obstacles - np.array(c)).T).min()) for c in cells)
        # the compiled version reads fewer points (every 0.25 cells), so it can only miss cells
        assert polyline_clearance(context.clearance, points, 0.25) >= brute - 1e-12
        assert polyline_clearance(context.clearance, points, 0.001) == pytest.approx(brute)
    length, turning = length_and_turning(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [3.0, 4.0], [0.0, 0.0]]))
    assert length == pytest.approx(12.0) and turning == pytest.approx(math.pi / 2 + (math.pi - math.atan2(3, 4)))


def test_queries_are_reachable_prefix_stable_banded_and_exact() -> None:
    world = terrain.make("grid-maze-v1", size=21, decimation=0.1, seed=2)
    region = largest_region(world.free)
    uniform = sample_queries(world, 2, 30, Sampling(), seed=5, map_index=3)
    shorter = sample_queries(world, 2, 7, Sampling(), seed=5, map_index=3)
    for long, short in zip(uniform, shorter):
        np.testing.assert_array_equal(long.starts[:7], short.starts)
        exact = networkx_costs_to(world.cost, long.goal)
        assert region[long.goal] and all(region[tuple(s)] and tuple(s) != long.goal for s in long.starts)
        np.testing.assert_allclose(long.optimum, exact[long.starts[:, 0], long.starts[:, 1]], rtol=1e-9)
        assert len({tuple(s) for s in long.starts}) == 30  # no repeats while the region has cells left
    bands = Sampling("bands", ((0.0, 0.3), (0.7, 1.0)))
    for goal_queries in sample_queries(world, 2, 12, bands, seed=5, map_index=3):
        exact = networkx_costs_to(world.cost, goal_queries.goal)
        others = exact[region & np.isfinite(exact)]
        others = others[others > 0]
        near, far = np.quantile(others, 0.3, method="inverted_cdf"), np.quantile(others, 0.7, method="inverted_cdf")
        assert (goal_queries.band == np.arange(12) % 2).all()
        assert (goal_queries.optimum[goal_queries.band == 0] <= near + 1e-9).all()
        assert (goal_queries.optimum[goal_queries.band == 1] >= far - 1e-9).all()
    tiny = terrain.Terrain(np.array([[1.0, 1.0, np.inf, 1.0]]))
    repeated = sample_queries(tiny, 1, 5, Sampling(), seed=0, map_index=0)[0]
    assert {tuple(s) for s in repeated.starts} == {(0, 0), (0, 1)} - {repeated.goal}  # a 2-cell region repeats its one start


def _brute_cluster(values: np.ndarray, cluster: np.ndarray, weights: np.ndarray, statistic) -> np.ndarray:
    out = []
    for row in weights.astype(int):
        chosen = np.concatenate([np.repeat(values[cluster == c][None], n, axis=0).ravel() for c, n in enumerate(row) if n])
        out.append(statistic(chosen))
    return np.array(out)


def _lower_median(x: np.ndarray) -> float:
    return float(np.sort(x)[(len(x) - 1) // 2])


def test_cluster_bootstrap_equals_explicit_resampling() -> None:
    rng = np.random.default_rng(6)
    cluster = np.repeat(np.arange(5), [3, 1, 4, 2, 5])
    values = np.where(rng.random(cluster.size) < 0.2, np.inf, rng.normal(1.0, 0.3, cluster.size))
    weights = resample_weights(5, seed=11, resamples=300)
    assert (weights.sum(axis=1) == 5).all()
    finite = np.where(np.isfinite(values), values, 0.0)
    mean = cluster_mean(finite, cluster, weights)
    explicit = _brute_cluster(finite, cluster, weights, np.mean)
    assert mean.value == pytest.approx(finite.mean())
    assert (mean.low, mean.high) == pytest.approx(tuple(np.percentile(explicit, [2.5, 97.5], method="inverted_cdf")))
    median = cluster_median(values, cluster, weights)
    explicit = _brute_cluster(values, cluster, weights, _lower_median)
    assert median.value == _lower_median(values)
    assert (median.low, median.high) == tuple(np.percentile(explicit, [2.5, 97.5], method="inverted_cdf"))
    ratio = cluster_geometric_mean(np.exp(finite), cluster, weights)
    assert ratio.value == pytest.approx(math.exp(finite.mean())) and ratio.low <= ratio.value <= ratio.high
    single = cluster_mean(finite[:3], np.zeros(3, dtype=int), resample_weights(1, seed=0))
    assert single.low is None and single.high is None and single.n == 3


@pytest.mark.parametrize("largest_rover", [3 << 20, 1 << 62])  # keys packed into int64; too wide for it
def test_runs_are_paired_by_their_exact_query_even_past_a_million_rovers(largest_rover: int) -> None:
    from compare.results.summary import _pair_index

    fields = ("map_index", "goal_index", "rover_index")
    rng = np.random.default_rng(3)
    rovers = rng.integers(0, largest_rover, 60)
    queries = {(int(m), int(g), int(r)) for m, g, r in zip(rng.integers(0, 3, 60), rng.integers(0, 2, 60), rovers)}
    queries |= {(0, 0, 5), (0, 0, 5 + (1 << 20)), (0, 1, 5)}  # equal under 20-bit packing of the rover index
    listed = sorted(queries)
    a = [q for q in listed if rng.random() < 0.7]
    b = [q for q in rng.permutation(np.array(listed)).tolist() if rng.random() < 0.7]
    columns = lambda rows: {f: np.array([q[i] for q in rows], dtype=np.int64) for i, f in enumerate(fields)}  # noqa: E731
    ia, ib = _pair_index(columns(a), columns(b), fields)
    paired = sorted((a[i], tuple(b[j])) for i, j in zip(ia, ib))
    assert paired == sorted((q, q) for q in set(a) & {tuple(q) for q in b})
