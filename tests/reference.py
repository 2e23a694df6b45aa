"""An independent, deliberately plain re-statement of the move rule for the tests.

It shares no code with terrain/moves.py or the kernels: if both agree on
hundreds of maps, both are right or both misread DESIGN.md the same way.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np

STEPS = [(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)]


def legal_moves(cost: np.ndarray, r: int, c: int):
    """Yield (neighbour, move cost) for every legal move out of the free cell (r, c)."""
    h, w = cost.shape

    def free(a: int, b: int) -> bool:
        return 0 <= a < h and 0 <= b < w and math.isfinite(cost[a, b])

    for dr, dc in STEPS:
        nr, nc = r + dr, c + dc
        if not free(nr, nc):
            continue
        if dr and dc and not (free(r + dr, c) and free(r, c + dc)):
            continue
        length = math.sqrt(2) if dr and dc else 1.0
        yield (nr, nc), length * (cost[r, c] + cost[nr, nc]) / 2


def networkx_graph(cost: np.ndarray) -> nx.DiGraph:
    graph = nx.DiGraph()
    h, w = cost.shape
    for r in range(h):
        for c in range(w):
            if math.isfinite(cost[r, c]):
                graph.add_node((r, c))
                for v, weight in legal_moves(cost, r, c):
                    graph.add_edge((r, c), v, weight=weight)
    return graph


def networkx_costs_to(cost: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Optimal cost from every cell to ``goal`` (inf where unreachable)."""
    graph = networkx_graph(cost)
    lengths = nx.single_source_dijkstra_path_length(graph.reverse(copy=False), goal)
    out = np.full(cost.shape, np.inf)
    for cell, value in lengths.items():
        out[cell] = value
    return out


def random_map(rng: np.random.Generator, max_side: int = 20, weighted: bool | None = None) -> np.ndarray:
    """A random cost grid: random shape (1xN included), density, optional weights."""
    h = int(rng.integers(1, max_side + 1))
    w = int(rng.integers(1, max_side + 1))
    density = float(rng.uniform(0.0, 0.45))
    weighted = bool(rng.integers(2)) if weighted is None else weighted
    cost = rng.uniform(1.0, 10.0, size=(h, w)) if weighted else np.ones((h, w))
    cost[rng.random((h, w)) < density] = np.inf
    return cost


def random_free_cell(rng: np.random.Generator, cost: np.ndarray) -> tuple[int, int] | None:
    cells = np.argwhere(np.isfinite(cost))
    if len(cells) == 0:
        return None
    r, c = cells[rng.integers(len(cells))]
    return int(r), int(c)
