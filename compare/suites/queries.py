"""Query sampling: goals and rover starts, drawn once per map, with their exact optima.

Goals are drawn uniformly, without replacement, from the largest connected
free region of the map; starts uniformly from the other cells of that region
(every one reaches the goal).  With distance bands (as in Neural A* and GPPN)
rover i is drawn from band ``i % len(bands)``: the cells whose optimal cost to
the goal lies between two quantiles of that cost over the region.

Starts are prefix-stable: the first K starts of a goal are the same whatever
larger number is drawn, so a multi-rover sweep (K = 1, 10, 100) plans nested
query sets and K=10 results are a subset of K=100's queries.  Within a band,
starts repeat only once every cell of the band has been drawn.

The optimum of each query is the ground-truth cost (``terrain.path_cost``) of
the path the exact backward Dijkstra (``planners.dijkstra.cost_to_go``) gives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.dijkstra import CostToGo, cost_to_go
from planners.seeds import GOALS_STREAM, STARTS_STREAM, stream
from terrain import Terrain, largest_region

UNIFORM = "uniform"
BANDS = "bands"


class QuerySamplingError(ValueError):
    """A map cannot host the queries the suite asks for."""


@dataclass(frozen=True)
class Sampling:
    """How starts are drawn: ``uniform`` over the region, or in quantile ``bands`` of the optimal cost."""

    rule: str = UNIFORM
    bands: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.rule not in (UNIFORM, BANDS):
            raise ValueError(f"sampling rule must be {UNIFORM!r} or {BANDS!r}; got {self.rule!r}")
        if self.rule == BANDS:
            if not self.bands:
                raise ValueError("band sampling needs at least one (low, high) quantile band")
            for low, high in self.bands:
                if not 0.0 <= low < high <= 1.0:
                    raise ValueError(f"a band must satisfy 0 <= low < high <= 1; got {(low, high)}")
        elif self.bands:
            raise ValueError("uniform sampling takes no bands")

    def record(self) -> dict:
        return {"rule": self.rule, "bands": [list(b) for b in self.bands]}


@dataclass(frozen=True, eq=False)
class StatedProblems:
    """Where a goal's rovers come from in a problem file (a MovingAI scenario), and what the file states.

    ``index`` is each problem's position among its file's problems (0-based),
    ``optimum`` the optimal length the file gives, and ``agrees`` whether that
    equals the exact optimum within the file's own rounding; a False is a data
    error of the file, reported, never used to score.
    """

    index: np.ndarray
    optimum: np.ndarray
    agrees: np.ndarray

    def take(self, k: int) -> StatedProblems:
        return StatedProblems(self.index[:k], self.optimum[:k], self.agrees[:k])


@dataclass(frozen=True, eq=False)
class GoalQueries:
    """One goal and its rovers: ``starts`` (n, 2) cells, their ``optimum`` costs and ``band`` indices.

    ``stated`` is set when the queries were read from a problem file rather than sampled.
    """

    goal: tuple[int, int]
    starts: np.ndarray
    optimum: np.ndarray
    band: np.ndarray
    stated: StatedProblems | None = None

    def take(self, k: int) -> GoalQueries:
        """The first k rovers (the query set of a K = k task)."""
        stated = None if self.stated is None else self.stated.take(k)
        return GoalQueries(self.goal, self.starts[:k], self.optimum[:k], self.band[:k], stated)


def _stream(rng: np.random.Generator, cells: np.ndarray, count: int) -> np.ndarray:
    """``count`` cells drawn as successive random permutations of ``cells`` (prefix-stable)."""
    if count == 0:
        return cells[:0]
    rounds = -(-count // len(cells))
    order = np.concatenate([rng.permutation(len(cells)) for _ in range(rounds)])[:count]
    return cells[order]


def _band_cells(cells: np.ndarray, costs: np.ndarray, sampling: Sampling) -> list[np.ndarray]:
    if sampling.rule == UNIFORM:
        return [cells]
    groups = []
    for low, high in sampling.bands:
        lo, hi = np.quantile(costs, [low, high], method="inverted_cdf")
        groups.append(cells[(costs >= lo) & (costs <= hi)])
    return groups


def exact_optima(field: CostToGo, starts: np.ndarray) -> np.ndarray:
    """Each start's optimum: the cost of the path the exact backward Dijkstra ``field`` (run on the true map) gives."""
    return field.paths().from_starts(starts)[2]


def sample_queries(world: Terrain, goals: int, rovers: int, sampling: Sampling, seed: int, map_index: int) -> list[GoalQueries]:
    """``goals`` goals on ``world``, each with ``rovers`` starts and their exact optima.

    Seeds derive from ``(seed, map_index)`` only, so every map's queries are
    independent of the number of maps and of the order they are built in.
    """
    region = largest_region(world.free)
    cells = np.argwhere(region)
    if len(cells) < 2:
        raise QuerySamplingError(f"map {map_index} has no two connected free cells to join")
    if goals > len(cells):
        raise QuerySamplingError(f"map {map_index} has {len(cells)} connected free cells, fewer than the {goals} goals asked for")
    goal_rng = np.random.default_rng(stream(seed, map_index, GOALS_STREAM))
    out = []
    for goal_index, cell in enumerate(cells[goal_rng.choice(len(cells), size=goals, replace=False)]):
        goal = (int(cell[0]), int(cell[1]))
        field = cost_to_go(world, goal)
        others = cells[~np.all(cells == cell, axis=1)]
        groups = _band_cells(others, field.cost[others[:, 0], others[:, 1]], sampling)
        band = np.arange(rovers) % len(groups)
        starts = np.empty((rovers, 2), dtype=np.int64)
        for b, group in enumerate(groups):
            rng = np.random.default_rng(stream(seed, map_index, STARTS_STREAM, goal_index, b))
            starts[band == b] = _stream(rng, group, int(np.count_nonzero(band == b)))
        out.append(GoalQueries(goal, starts, exact_optima(field, starts), band.astype(np.int64)))
    return out
