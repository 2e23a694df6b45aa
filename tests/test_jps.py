"""Jump-point search against the project's Dijkstra on random uniform maps, and its refusal of weighted maps."""

from __future__ import annotations

import gc
import math

import numpy as np
import pytest

import planners
from planners import Budget, Status
from terrain import Terrain, path_cost


def move_counts(batch) -> tuple[np.ndarray, np.ndarray]:
    """(straight, diagonal) moves on each rover's path of a RoverBatch (0, 0 for empty paths).

    On a uniform map a path costs c * (straight + sqrt(2) * diagonal), and
    sqrt(2) is irrational, so two paths cost the same exactly when both
    counts agree: an exact comparison, free of float summation order.
    """
    steps = np.abs(np.diff(batch.points, axis=0)).sum(axis=1) if len(batch.points) > 1 else np.zeros(0, dtype=np.int64)
    empty = batch.lengths == 0
    first = np.where(empty, 0, batch.offsets[:-1])
    last = np.where(empty, 0, batch.offsets[1:] - 1)
    counts = []
    for kind in (1, 2):
        running = np.concatenate([[0], np.cumsum(steps == kind)])
        counts.append(running[last] - running[first])
    return counts[0], counts[1]


def assert_legal_paths(cost: np.ndarray, goal, batch) -> None:
    """Every solved path starts at its start, ends at the goal and takes only legal moves (vectorised)."""
    free = np.isfinite(cost)
    for k in np.flatnonzero(batch.codes == planners.plan.CODE[Status.SOLVED]).tolist():
        path = batch.path(k)
        assert tuple(path[0]) == tuple(batch.starts[k]) and tuple(path[-1]) == tuple(goal)
        assert free[path[:, 0], path[:, 1]].all(), f"rover {k} enters an obstacle"
        delta = np.diff(path, axis=0)
        assert (np.abs(delta).max(axis=1, initial=1) == 1).all(), f"rover {k} jumps"
        diagonal = (delta[:, 0] != 0) & (delta[:, 1] != 0)
        rows, cols = path[:-1][diagonal], delta[diagonal]
        beside = free[rows[:, 0] + cols[:, 0], rows[:, 1]] & free[rows[:, 0], rows[:, 1] + cols[:, 1]]
        assert beside.all(), f"rover {k} cuts a corner"


def random_uniform_maps(seed: int, count: int, sides: tuple[int, int]):
    rng = np.random.default_rng(seed)
    while count:
        h, w = (int(v) for v in rng.integers(sides[0], sides[1] + 1, size=2))
        cost = np.full((h, w), float(rng.choice([1.0, 1.0, 3.0])))  # uniform, at cost 1 or 3
        cost[rng.random((h, w)) < rng.choice([0.0, 0.1, 0.25, 0.4])] = np.inf
        free = np.argwhere(np.isfinite(cost))
        if len(free) == 0:
            continue
        count -= 1
        yield cost, tuple(int(v) for v in free[rng.integers(len(free))])


@pytest.mark.parametrize(
    ("seed", "count", "sides", "starts"), [(1, 250, (1, 12), None), (2, 25, (13, 48), None), (3, 6, (90, 160), 300)]
)
def test_jps_is_exact_for_every_start(seed, count, sides, starts):
    """Same status and the same (straight, diagonal) move counts as Dijkstra's optimal path, for every start (or a sample)."""
    jps, dijkstra = planners.make("jps"), planners.make("dijkstra")
    rng = np.random.default_rng(seed)
    for cost, goal in random_uniform_maps(seed, count, sides):
        world = Terrain(cost)
        cells = np.argwhere(world.free)
        if starts is not None:
            cells = cells[rng.choice(len(cells), size=min(starts, len(cells)), replace=False)]
        got, expected = jps.plan(world, goal, cells).batch, dijkstra.plan(world, goal, cells).batch
        assert np.array_equal(got.codes, expected.codes), "solved / NO_PATH differ from Dijkstra"
        assert set(got.codes.tolist()) <= {planners.plan.CODE[Status.SOLVED], planners.plan.CODE[Status.NO_PATH]}
        for ours, theirs in zip(move_counts(got), move_counts(expected)):
            assert np.array_equal(ours, theirs), f"a path of other cost than Dijkstra's on a {cost.shape} map, goal {goal}"
        np.testing.assert_allclose(got.costs, expected.costs, rtol=1e-12)  # inf where unreachable
        solved = np.isfinite(got.costs)
        assert (got.lengths[~solved] == 0).all()
        assert_legal_paths(cost, goal, got)


def test_reported_cost_is_the_project_cost_of_the_full_path():
    world = Terrain.from_obstacles(np.random.default_rng(4).random((60, 70)) < 0.2)
    cells = np.argwhere(world.free)[::37]
    plan = planners.make("jps").plan(world, tuple(cells[0]), cells)
    for rover in plan.rovers:
        if rover.solved:
            assert rover.cost == path_cost(world.cost, rover.path)


def test_start_is_goal_and_walled_in_goal():
    world = Terrain.from_obstacles(np.zeros((6, 6), dtype=bool))
    rover = planners.make("jps").plan(world, (2, 3), (2, 3))[0]
    assert rover.solved and rover.cost == 0.0 and [tuple(p) for p in rover.path] == [(2, 3)]
    blocked = np.zeros((7, 7), dtype=bool)
    blocked[1:6, 1:6] = True
    blocked[3, 3] = False
    plan = planners.make("jps").plan(Terrain.from_obstacles(blocked), (3, 3), [(0, 0), (6, 6)])
    assert plan.statuses == [Status.NO_PATH, Status.NO_PATH]


def test_no_corner_cutting_and_full_cell_paths():
    blocked = np.zeros((2, 2), dtype=bool)
    blocked[0, 1] = True
    rover = planners.make("jps").plan(Terrain.from_obstacles(blocked), (0, 0), (1, 1))[0]
    assert [tuple(p) for p in rover.path] == [(1, 1), (1, 0), (0, 0)] and rover.cost == 2.0
    rover = planners.make("jps").plan(Terrain.from_obstacles(np.zeros((5, 9), dtype=bool)), (0, 8), (4, 0))[0]
    assert len(rover.path) == 9 and math.isclose(rover.cost, 4 + 4 * math.sqrt(2))  # every cell, not just the turn


def test_jps_expands_far_fewer_nodes_than_astar():
    """Rooms joined by doors: JPS expands the doorways, A* every cell near the way."""
    blocked = np.zeros((200, 200), dtype=bool)
    blocked[40::40, :] = blocked[:, 40::40] = True
    for door in range(19, 200, 40):
        blocked[40::40, door : door + 3] = blocked[door : door + 3, 40::40] = False
    world = Terrain.from_obstacles(blocked)
    jps, astar = (
        planners.make("jps").plan(world, (199, 199), (0, 0))[0],
        planners.make("astar").plan(world, (199, 199), (0, 0))[0],
    )
    assert jps.solved and math.isclose(jps.cost, astar.cost, rel_tol=1e-12)
    assert jps.expansions * 20 < astar.expansions


def test_weighted_map_is_refused_with_a_clear_message():
    cost = np.ones((8, 8))
    cost[2, 2] = 2.0
    with pytest.raises(ValueError, match="jps needs a uniform-cost map.*cost 1 to 2.*astar or dijkstra"):
        planners.make("jps").plan(Terrain(cost), (0, 0), (7, 7))


def test_budget_gives_timeout_and_is_reproducible():
    world = Terrain.from_obstacles(np.random.default_rng(9).random((80, 80)) < 0.3)
    free = np.argwhere(world.free)
    start, goal = tuple(free[0]), tuple(free[-1])
    tight = [planners.make("jps").plan(world, goal, start, budget=Budget(expansions=3))[0] for _ in range(2)]
    assert [r.status for r in tight] == [Status.TIMEOUT] * 2 and tight[0].expansions == tight[1].expansions == 3
    assert planners.make("jps").plan(world, goal, start, budget=Budget(seconds=30)).statuses[0] != Status.TIMEOUT


def test_jps_passes_the_conformance_suite():
    """Its uniform_costs tag keeps the suite on uniform maps and adds the check that weighted ones are refused."""
    assert "check_refuses_weighted_maps" in planners.check_planner(planners.make("jps"))


def test_reused_workspace_gives_the_same_answers_and_frees_with_the_map():
    """A second call on one map reuses its arrays (other goal, other starts) with answers equal to a fresh call's."""
    from planners.jps import _SPARE

    world = Terrain.from_obstacles(np.random.default_rng(10).random((50, 60)) < 0.25)
    cells = np.argwhere(world.free)[::11]
    jps = planners.make("jps")
    jps.plan(world, tuple(cells[0]), cells)
    assert world in _SPARE
    again = jps.plan(world, tuple(cells[-1]), cells[::-1]).batch
    fresh = jps.plan(Terrain(world.cost), tuple(cells[-1]), cells[::-1]).batch
    assert np.array_equal(again.codes, fresh.codes) and np.array_equal(again.points, fresh.points)
    assert np.array_equal(again.expansions, fresh.expansions)
    count = len(_SPARE)
    del world
    gc.collect()
    assert len(_SPARE) < count


def brute_force_jump(free: np.ndarray, row: int, col: int, d_row: int, d_col: int) -> int:
    """The straight-jump entry of (row, col) by walking the grid: +k at the first cell ahead with a forced
    neighbour, -k when k free cells lie ahead before an obstacle or the edge."""
    h, w = free.shape

    def is_free(r: int, c: int) -> bool:
        return 0 <= r < h and 0 <= c < w and bool(free[r, c])

    k = 0
    while is_free(row + (k + 1) * d_row, col + (k + 1) * d_col):
        k += 1
        r, c = row + k * d_row, col + k * d_col
        for s_row, s_col in ((d_col, d_row), (-d_col, -d_row)):  # the two sides, at right angles
            if is_free(r + s_row, c + s_col) and not is_free(r - d_row + s_row, c - d_col + s_col):
                return k
    return -k


def test_jump_table_agrees_with_walking_the_grid():
    """The per-map table the search looks straight jumps up in, against a plain walk, on random maps of any shape."""
    from planners.jps import _Workspace
    from terrain.moves import ACTION_DELTAS

    rng = np.random.default_rng(12)
    for _ in range(40):
        h, w = (int(v) for v in rng.integers(1, 16, size=2))
        world = Terrain.from_obstacles(rng.random((h, w)) < rng.choice([0.1, 0.3, 0.5]))
        table = _Workspace.allocate(world).jumps.reshape(h + 2, w + 2, 4)[1:-1, 1:-1]
        for r, c in np.argwhere(world.free).tolist():
            expected = [brute_force_jump(world.free, r, c, *ACTION_DELTAS[a]) for a in range(4)]
            assert table[r, c].tolist() == expected, f"cell {(r, c)} of a {h}x{w} map"


def test_a_search_cut_into_many_chunks_ends_as_one_uncut(monkeypatch):
    """A time budget runs the kernel in chunks: what it holds between them (heap and least-f stack) must survive."""
    import planners.kernels.drive

    world = Terrain.from_obstacles(np.random.default_rng(13).random((120, 140)) < 0.25)
    cells = np.argwhere(world.free)
    goal, starts = tuple(cells[-1]), cells[:: len(cells) // 12]
    whole = planners.make("jps").plan(Terrain(world.cost), goal, starts).batch
    monkeypatch.setattr(planners.kernels.drive, "CHUNK", 3)
    cut = planners.make("jps").plan(Terrain(world.cost), goal, starts, budget=Budget(seconds=60)).batch
    assert np.array_equal(cut.codes, whole.codes) and np.array_equal(cut.points, whole.points)
    assert np.array_equal(cut.expansions, whole.expansions)
