"""D* Lite: every repair equals a fresh exact optimum (scipy), on hundreds of random edits."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from reference import legal_moves
from scipy.sparse import csgraph

import planners
import terrain
from planners.dstar_lite import DStarLite, DStarLitePlanner
from planners.testing import parametrize_with_checks
from terrain import Terrain, TerrainError, move_graph, path_cost, path_violation

REL = 1e-9


def exact_cost(cost: np.ndarray, start, goal) -> float:
    """Optimal cost from start to goal by scipy on the move graph, independent of our kernels."""
    h, w = cost.shape
    return float(csgraph.dijkstra(move_graph(cost), indices=goal[0] * w + goal[1])[start[0] * w + start[1]])


def assert_optimal(search: DStarLite, rover: planners.RoverPlan) -> None:
    cost = np.array(search.cost)
    best = exact_cost(cost, search.start, search.goal)
    where = f"rover {search.start} -> goal {search.goal}"
    if not math.isfinite(best):
        assert rover.status is planners.Status.NO_PATH, f"{where}: {rover.status}, but no path exists"
        return
    assert rover.status is planners.Status.SOLVED, f"{where}: {rover.status}, but the optimum is {best}"
    assert math.isclose(rover.cost, best, rel_tol=REL), f"{where}: repaired cost {rover.cost}, fresh optimum {best}"
    assert path_violation(cost, rover.path) is None, path_violation(cost, rover.path)
    assert tuple(rover.path[0]) == search.start and tuple(rover.path[-1]) == search.goal
    assert math.isclose(rover.cost, path_cost(cost, rover.path), rel_tol=REL)


@parametrize_with_checks([DStarLitePlanner()])
def test_dstar_lite_conforms(planner, check):
    check(planner)


def test_registered_by_name():
    planner = planners.make("dstar_lite")
    assert isinstance(planner, DStarLitePlanner)
    assert planners.available()["dstar_lite"].tags == {"optimal", "incremental"}


# -- random drives with random edits ----------------------------------------------


def edit_cells(rng: np.random.Generator, cost: np.ndarray, path: np.ndarray, near: bool, keep: set) -> list:
    """A few cells near the current path (within 2 cells) or far from it (more than 3 away)."""
    h, w = cost.shape
    cells = np.argwhere(np.ones_like(cost, dtype=bool))
    if len(path):
        gap = np.abs(cells[:, None, :] - path[None, :, :]).max(axis=2).min(axis=1)
        pool = cells[gap <= 2] if near else cells[gap > 3]
    else:
        pool = cells
    pool = [tuple(int(v) for v in cell) for cell in pool if tuple(cell) not in keep]
    if not pool:
        return []
    count = min(len(pool), int(rng.integers(1, 6)))
    return [pool[i] for i in rng.choice(len(pool), size=count, replace=False)]


def new_costs(rng: np.random.Generator, cost: np.ndarray, cells: list, weighted: bool) -> list[float]:
    """Block free cells, unblock obstacles, and on weighted maps also re-weight free cells."""
    out = []
    for cell in cells:
        free = math.isfinite(cost[cell])
        if weighted and free and rng.random() < 0.4:
            out.append(float(rng.uniform(1.0, 6.0)))
        elif free:
            out.append(math.inf)
        else:
            out.append(float(rng.uniform(1.0, 6.0)) if weighted else 1.0)
    return out


def drive(seed: int, weighted: bool, near: bool, replans: int) -> int:
    """Drive a rover along its repaired plans while cells change; check every repair."""
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(8, 26, size=2))
    cost = rng.uniform(1.0, 6.0, size=(h, w)) if weighted else np.ones((h, w))
    cost[rng.random((h, w)) < rng.uniform(0.1, 0.35)] = np.inf
    free = np.argwhere(np.isfinite(cost))
    if len(free) < 2:
        return 0
    goal, start = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), size=2, replace=False))
    search = DStarLite(Terrain(cost), goal, start, max_cost=6.0)
    checked = 0
    for _ in range(replans):
        rover = search.plan()
        assert_optimal(search, rover)
        checked += 1
        path = rover.path if rover.solved else np.empty((0, 2), dtype=np.int64)
        if rover.solved and len(path) > 1:
            search.move_to(tuple(int(v) for v in path[min(len(path) - 1, int(rng.integers(1, 4)))]))
        elif rng.random() < 0.3:  # stuck: the rover is carried elsewhere
            free = np.argwhere(np.isfinite(search.cost))
            search.move_to(tuple(int(v) for v in free[rng.integers(len(free))]))
        cells = edit_cells(rng, search.cost, path, near, keep={search.start})
        if cells:
            search.update(np.array(cells), new_costs(rng, search.cost, cells, weighted))
    return checked


@pytest.mark.parametrize("weighted", [False, True], ids=["uniform", "weighted"])
@pytest.mark.parametrize("near", [True, False], ids=["near", "far"])
def test_repairs_equal_the_fresh_optimum(weighted, near):
    seed = 1000 + 10 * weighted + near
    checked = sum(drive(seed + 100 * i, weighted, near, replans=25) for i in range(6))
    assert checked >= 140  # four cases: >= 560 repairs in all


def test_edits_that_reach_the_goal_itself():
    """Blocking the goal is NO_PATH, not an error; reopening it finds the path again."""
    cost = np.ones((9, 9))
    cost[4, 1:8] = np.inf
    search = DStarLite(Terrain(cost), (8, 4), (0, 4))
    assert_optimal(search, search.plan())
    search.update([(8, 4)], [math.inf])
    assert search.plan().status is planners.Status.NO_PATH
    search.move_to((1, 4))
    assert search.plan().status is planners.Status.NO_PATH
    search.update([(8, 4)], [3.0])
    assert_optimal(search, search.plan())


def test_a_closed_wall_and_a_reopened_gap():
    cost = np.ones((12, 12))
    cost[6, :] = np.inf
    cost[6, 9] = 1.0
    search = DStarLite(Terrain(cost), (11, 0), (0, 0))
    first = search.plan()
    assert_optimal(search, first)
    assert (6, 9) in map(tuple, first.path)
    search.update([(6, 9)], [math.inf])
    closed = search.plan()
    assert closed.status is planners.Status.NO_PATH and closed.cost == math.inf
    search.move_to((2, 3))
    search.update([(6, 2)], [1.0])  # a new gap, nearer
    assert_optimal(search, search.plan())
    search.update([(6, 2), (6, 9)], [math.inf, 1.0])  # the old gap again, the new one shut
    rover = search.plan()
    assert_optimal(search, rover)
    assert (6, 9) in map(tuple, rover.path)


def test_a_changed_cell_changes_the_diagonal_between_its_neighbours():
    """The move N-of-x <-> E-of-x has x beside it: its legality follows x, though x is not an end.

    An update that touched only the moves into and out of x would keep the
    diagonal after x is blocked (cost sqrt 2 instead of 2) and miss it when x
    is freed again.
    """
    search = DStarLite(Terrain(np.ones((3, 3))), (0, 1), (1, 2))
    assert math.isclose(search.plan().cost, math.sqrt(2))
    steps = [([(1, 1)], [math.inf]), ([(0, 2)], [math.inf]), ([(1, 1)], [1.0]), ([(0, 2)], [1.0])]
    for cells, costs in steps:
        search.update(cells, costs)
        assert_optimal(search, search.plan())
    assert math.isclose(search.plan().cost, math.sqrt(2))


def test_costs_below_the_heuristic_floor_keep_it_exact():
    """New cells cheaper than any on the first map shrink the heuristic; the queue is re-keyed."""
    rng = np.random.default_rng(3)
    cost = rng.uniform(4.0, 6.0, size=(15, 15))
    cost[rng.random((15, 15)) < 0.2] = np.inf
    cost[0, 0] = cost[14, 14] = 5.0
    search = DStarLite(Terrain(cost), (14, 14), (0, 0))
    assert_optimal(search, search.plan())
    for _ in range(10):
        cells = [tuple(int(v) for v in rng.integers(0, 15, size=2)) for _ in range(6)]
        cells = [c for c in dict.fromkeys(cells) if c != search.start]
        search.update(np.array(cells), rng.uniform(1.0, 2.0, size=len(cells)))
        assert_optimal(search, search.plan())


def test_a_budget_interrupts_and_the_next_call_resumes():
    cost = np.ones((40, 40))
    search = DStarLite(Terrain(cost), (39, 39), (0, 0))
    assert search.plan(planners.Budget(expansions=5)).status is planners.Status.TIMEOUT
    rover = search.plan()
    assert_optimal(search, rover)
    assert search.expansions == 5 + rover.expansions


def corner_query(map_: Terrain):
    """The free cells of the largest region nearest the NW and the SE corner."""
    _, labels = csgraph.connected_components(move_graph(map_.cost), directed=False)
    labels = labels.reshape(map_.shape)
    cells = np.argwhere(map_.free & (labels == np.bincount(labels[map_.free]).argmax()))
    return tuple(int(v) for v in cells[np.argmin(cells.sum(1))]), tuple(int(v) for v in cells[np.argmax(cells.sum(1))])


def test_a_repair_near_the_rover_reuses_the_search():
    """What D* Lite is for: blocking the path just ahead of the rover costs a fraction of a new search."""
    repaired = fresh = 0
    for seed in (0, 1, 3, 4):
        map_ = terrain.make("grid-random-v1", size=64, density=0.25, seed=seed)
        start, goal = corner_query(map_)
        search = DStarLite(map_, goal, start)
        path = search.plan().path
        search.move_to(tuple(int(v) for v in path[2]))
        search.update([tuple(int(v) for v in path[5])], [math.inf])
        rover = search.plan()
        assert_optimal(search, rover)
        repaired += rover.expansions
        fresh += DStarLite(Terrain(np.array(search.cost)), goal, search.start).plan().expansions
    assert repaired * 5 < fresh


def test_rover_on_an_obstacle_and_bad_updates():
    search = DStarLite(Terrain(np.ones((5, 6))), (4, 5), (0, 0))
    search.update([(0, 0)], [math.inf])
    assert search.plan().status is planners.Status.INVALID
    for cells, costs, message in [
        ([(5, 0)], [1.0], "outside the 5x6 map"),
        ([(0, -1)], [1.0], "outside"),
        ([(1, 1)], [0.5], ">= 1"),
        ([(1, 1)], [math.nan], ">= 1"),
        ([(1, 1)], [-math.inf], ">= 1"),
        ([(1.0, 1.0)], [2.0], "integer"),
        ([(1, 1), (1, 1)], [2.0, 3.0], "twice"),
        ([(1, 1), (2, 2)], [2.0, 3.0, 4.0], "one number or 2"),
    ]:
        with pytest.raises(ValueError, match=message):
            search.update(cells, costs)
    with pytest.raises(TerrainError, match="outside"):
        search.move_to((9, 9))
    with pytest.raises(ValueError, match="too large"):
        search.update([(2, 2)], [1e300])
    with pytest.raises(TerrainError, match="on an obstacle"):
        DStarLite(Terrain(np.array([[1.0, np.inf]])), (0, 1), (0, 0))
    assert search.update([(2, 2), (3, 3)], 1.0) == 0  # already cost 1: nothing changed
    assert not search.cost.flags.writeable


def test_the_session_never_changes_the_terrain_it_started_from():
    map_ = Terrain(np.ones((6, 6)))
    search = planners.make("dstar_lite").session(map_, (5, 5), (0, 0))
    search.update([(2, 2), (3, 3)], [math.inf, 4.0])
    assert np.array_equal(map_.cost, np.ones((6, 6)))
    assert search.cost[2, 2] == math.inf and search.cost[3, 3] == 4.0


# -- why the keys are integers -------------------------------------------------------


class FloatKeyDStarLite:
    """The textbook D* Lite (basic version) with float keys, on tests/reference.py's move rule.

    Only here to show the failure our integer keys prevent; it is not used
    to check anything else.
    """

    def __init__(self, cost: np.ndarray, goal, start) -> None:
        self.cost = np.array(cost, dtype=float)
        self.goal, self.start = goal, start
        self.km = 0.0
        self.g: dict = {}
        self.rhs: dict = {goal: 0.0}
        self.queued: dict = {}
        self.heap: list = []
        self._queue(goal)

    def key(self, s) -> tuple[float, float]:
        best = min(self.g.get(s, math.inf), self.rhs.get(s, math.inf))
        dr, dc = abs(s[0] - self.start[0]), abs(s[1] - self.start[1])
        return best + abs(dr - dc) + math.sqrt(2) * min(dr, dc) + self.km, best

    def _queue(self, s) -> None:
        self.queued[s] = self.key(s)
        heapq.heappush(self.heap, (self.queued[s], s))

    def _top(self):
        while self.heap and self.queued.get(self.heap[0][1]) != self.heap[0][0]:
            heapq.heappop(self.heap)  # a stale entry
        return self.heap[0] if self.heap else ((math.inf, math.inf), None)

    def _neighbours(self, s) -> list:
        return [v for v, _ in legal_moves(self.cost, *s)] if math.isfinite(self.cost[s]) else []

    def _update(self, s) -> None:
        if s != self.goal:
            moves = legal_moves(self.cost, *s) if math.isfinite(self.cost[s]) else []
            self.rhs[s] = min((weight + self.g.get(v, math.inf) for v, weight in moves), default=math.inf)
        self.queued.pop(s, None)
        if self.g.get(s, math.inf) != self.rhs.get(s, math.inf):
            self._queue(s)

    def compute(self) -> float:
        while True:
            key, u = self._top()
            if not (key < self.key(self.start) or self.rhs.get(self.start, math.inf) != self.g.get(self.start, math.inf)):
                return min(self.g.get(self.start, math.inf), self.rhs.get(self.start, math.inf))
            if key < self.key(u):
                self._queue(u)
            elif self.g.get(u, math.inf) > self.rhs.get(u, math.inf):
                self.g[u] = self.rhs[u]
                self.queued.pop(u)
                for v in self._neighbours(u):
                    self._update(v)
            else:
                self.g[u] = math.inf
                for v in self._neighbours(u):
                    self._update(v)
                self._update(u)

    def block(self, cell) -> None:
        self.cost[cell] = math.inf
        h, w = self.cost.shape
        for r in range(max(0, cell[0] - 1), min(h, cell[0] + 2)):
            for c in range(max(0, cell[1] - 1), min(w, cell[1] + 2)):
                self._update((r, c))


def test_float_keys_stop_early_where_integer_keys_do_not():
    """Regression case for floating-point keys on a sqrt 2 grid.

    Open 26x26 map, goal (0, 0), rover (25, 25): the optimal path is the
    diagonal and the octile heuristic is exact along it, so in exact
    arithmetic every diagonal cell s has the rover's first key,
    g(s) + h(rover, s) = g(rover), and the second key (g) puts s first.  In
    floats g(s) is a running sum of sqrt 2 and h a product: for s = (19, 19)
    k1(s) comes out one ulp *above* k1(rover).  Block (12, 12): the cells
    whose g rested on it turn inconsistent one after another up the
    diagonal; at (19, 19) the float queue ranks the rover first, the search
    stops, and it reports the stale 25 sqrt 2 (too low by 1.17).  Our keys
    are exact integers, equal where they should be equal.
    """
    cost = np.ones((26, 26))
    goal, rover, blocked, misordered = (0, 0), (25, 25), (12, 12), (19, 19)
    textbook = FloatKeyDStarLite(cost, goal, rover)
    assert math.isclose(textbook.compute(), 25 * math.sqrt(2))
    assert textbook.key(misordered)[0] > textbook.key(rover)[0]  # equal in exact arithmetic
    textbook.block(blocked)
    cost[blocked] = math.inf
    best = exact_cost(cost, rover, goal)
    assert best > 25 * math.sqrt(2) + 1.0
    assert math.isclose(textbook.compute(), 25 * math.sqrt(2))  # the float version's wrong answer
    assert misordered in textbook.queued  # left inconsistent when the search stopped

    search = DStarLite(Terrain(np.ones((26, 26))), goal, rover)
    search.plan()
    search.update([blocked], [math.inf])
    repaired = search.plan()
    assert math.isclose(repaired.cost, best, rel_tol=REL)
    assert_optimal(search, repaired)
