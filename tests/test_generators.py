"""Grid-map generators: the paper's rectangles, VIN-style gridworlds and DFS mazes."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

import terrain
from terrain import TerrainError

GRID_IDS = ("grid-rects-v1", "grid-vin-v1", "grid-maze-v1")


def free_cell_graph(free: np.ndarray) -> nx.Graph:
    """Free cells joined when 4-adjacent (built independently of the generators)."""
    graph = nx.Graph()
    cells = [tuple(map(int, rc)) for rc in np.argwhere(free)]
    graph.add_nodes_from(cells)
    for r, c in cells:
        for dr, dc in ((0, 1), (1, 0)):
            if r + dr < free.shape[0] and c + dc < free.shape[1] and free[r + dr, c + dc]:
                graph.add_edge((r, c), (r + dr, c + dc))
    return graph


@pytest.mark.parametrize("generator", GRID_IDS)
@pytest.mark.parametrize("size", [17, (12, 31), (40, 9)])
def test_grid_generators_are_deterministic_sized_and_uniform_cost(generator, size):
    first = terrain.make(generator, seed=5, size=size)
    again = terrain.make(generator, seed=5, size=size)
    other = terrain.make(generator, seed=6, size=size)
    shape = (size, size) if isinstance(size, int) else size
    assert first.shape == shape and first.image.shape == (1, *shape) and first.cell_px == 1
    assert np.array_equal(first.cost, again.cost) and np.array_equal(first.image, again.image)
    assert not np.array_equal(first.cost, other.cost)
    assert set(np.unique(first.cost)) <= {1.0, np.inf}
    assert np.array_equal(first.image[0] == 1, ~first.free)


@pytest.mark.parametrize("generator", GRID_IDS)
def test_spec_round_trips_through_json_and_make(generator):
    original = terrain.make(generator, seed=11, size=(21, 25))
    spec = json.loads(json.dumps(original.spec))
    assert spec["generator"] == generator and spec["seed"] == 11
    rebuilt = terrain.make(spec["generator"], seed=spec["seed"], **spec["params"])
    assert np.array_equal(rebuilt.cost, original.cost)
    assert rebuilt.spec == original.spec


@pytest.mark.parametrize("generator", ["grid-rects-v1", "grid-vin-v1"])
def test_border_wall_surrounds_the_map(generator):
    world = terrain.make(generator, seed=2, size=(14, 23))
    blocked = ~world.free
    assert blocked[0].all() and blocked[-1].all() and blocked[:, 0].all() and blocked[:, -1].all()
    assert world.free[1:-1, 1:-1].any()


def test_rectangles_stop_at_the_drawn_coverage():
    size, max_side_fraction = 64, 0.2
    max_side = round(max_side_fraction * (size - 2))
    for seed in range(20):
        world = terrain.make("grid-rects-v1", seed=seed, size=size, coverage=(0.2, 0.25), max_side_fraction=max_side_fraction)
        inner = ~world.free[1:-1, 1:-1]
        # the last rectangle may overshoot the target by at most its own area
        assert 0.2 <= inner.mean() <= 0.25 + max_side**2 / inner.size
        assert world.spec["obstacle_fraction"] == pytest.approx((~world.free).mean())


def test_rectangles_can_be_drawn_without_a_border():
    world = terrain.make("grid-rects-v1", seed=1, size=30, border=False, coverage=(0.0, 0.0))
    assert world.free.all()


def test_vin_gridworld_obstacle_count_is_bounded_by_the_rate():
    counts = []
    for seed in range(30):
        world = terrain.make("grid-vin-v1", seed=seed, size=16, obstacle_rate=0.2, max_obstacle_size=2)
        counts.append(world.spec["obstacles"])
        inner_blocked = (~world.free[1:-1, 1:-1]).sum()
        assert inner_blocked <= 4 * world.spec["obstacles"]
    assert 0 <= min(counts) and max(counts) <= round(0.2 * 14 * 14)
    assert len(set(counts)) > 5  # a random number of obstacles, not a fixed one


@pytest.mark.parametrize("size", [15, (11, 27), (16, 20)])
def test_dfs_maze_without_decimation_is_a_spanning_tree_of_the_maze_cells(size):
    world = terrain.make("grid-maze-v1", seed=3, size=size)
    graph = free_cell_graph(world.free)
    assert nx.is_tree(graph)
    rows, cols = (world.shape[0] - 1) // 2, (world.shape[1] - 1) // 2
    lattice = {(2 * i + 1, 2 * j + 1) for i in range(rows) for j in range(cols)}
    assert lattice <= set(graph.nodes)
    assert not world.free[:, 0].any() and not world.free[0].any()


@pytest.mark.parametrize("decimation", [0.1, 0.5, 1.0])
def test_decimation_removes_that_fraction_of_inner_walls_and_opens_loops(decimation):
    size = 21
    world = terrain.make("grid-maze-v1", seed=4, size=size, decimation=decimation)
    lattice = (size - 1) // 2
    inner_walls = 2 * lattice * (lattice - 1) - (lattice * lattice - 1)  # all walls between maze cells minus the tree's
    removed = world.spec["walls_removed"]
    assert removed == round(decimation * inner_walls)
    graph = free_cell_graph(world.free)
    assert nx.is_connected(graph)
    assert graph.number_of_edges() - graph.number_of_nodes() + 1 == removed  # each removed wall closes one loop


@pytest.mark.parametrize(
    ("generator", "params", "message"),
    [
        ("grid-rects-v1", {"coverage": (0.5, 0.2)}, "coverage"),
        ("grid-rects-v1", {"size": 2}, "3x3"),
        ("grid-rects-v1", {"max_side_fraction": 0.0}, "max_side_fraction"),
        ("grid-vin-v1", {"obstacle_rate": -0.1}, "obstacle_rate"),
        ("grid-vin-v1", {"max_obstacle_size": 0}, "max_obstacle_size"),
        ("grid-maze-v1", {"decimation": 1.5}, "decimation"),
        ("grid-maze-v1", {"size": (2, 9)}, "3x3"),
        ("grid-maze-v1", {"size": (0, 9)}, "size"),
    ],
)
def test_bad_parameters_name_the_problem(generator, params, message):
    with pytest.raises(TerrainError, match=message):
        terrain.make(generator, seed=0, **params)


def test_every_generator_is_registered_with_a_description():
    listed = terrain.available_generators()
    for generator in (*GRID_IDS, "mars-synth-v1"):
        assert listed[generator]


#: Values a JSON ``--param`` can carry that no parameter of a built-in generator takes.
NEVER_VALID = ["0.3", None, float("nan"), {"a": 1}, 10**400]
#: Values some parameters take and others must refuse.
SOMETIMES_VALID = [True, -1, 10**9, float("inf"), [1, 2, 3], [1.0, float("inf")]]
SMALL_SIZE = {"mars-synth-v1": 64}


@pytest.mark.parametrize("generator", [*GRID_IDS, "mars-synth-v1"])
def test_a_parameter_of_the_wrong_type_or_range_is_a_terrain_error_naming_it(generator):
    """Every parameter of every built-in generator: values no parameter takes are refused by name, others refused or used."""
    import inspect

    function = terrain.generators._GENERATORS[generator].function
    for name in (name for name in inspect.signature(function).parameters if name != "rng"):
        for value in NEVER_VALID:
            with pytest.raises(TerrainError, match=name):
                terrain.make(generator, seed=0, **{"size": SMALL_SIZE.get(generator, 16), name: value})
        for value in SOMETIMES_VALID:
            try:
                terrain.make(generator, seed=0, **{"size": SMALL_SIZE.get(generator, 16), name: value})
            except TerrainError as error:
                assert name in str(error) or "goal" in str(error) or "cells" in str(error), (name, value, str(error))


def test_switches_and_feature_counts_are_refused_where_they_would_be_read_wrongly():
    for border in (1, 0, "no", None):  # read by truthiness before
        with pytest.raises(TerrainError, match="border must be true or false"):
            terrain.make("grid-rects-v1", seed=0, size=16, border=border)
    with pytest.raises(TerrainError, match="rocks in one scene, .* lower rock_abundance"):
        terrain.make("mars-synth-v1", seed=0, size=64, meters_per_pixel=1000.0, crater_density=0.0, rock_abundance=0.3)
    with pytest.raises(TerrainError, match="craters in one scene, .* lower crater_density"):
        terrain.make("mars-synth-v1", seed=0, size=64, meters_per_pixel=1000.0)
    with pytest.raises(TerrainError, match="above the generators' limit"):
        terrain.make("grid-random-v1", seed=0, size=(20_000, 10_000))
