"""The Terrain model, its validation, the move rule and the built-in generator."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

import terrain
from terrain import ACTION_DELTAS, ACTION_NAMES, Terrain, TerrainError
from terrain.moves import edge_weight, fixed_point_scale, move_allowed, path_violation


def test_actions_follow_the_paper_order_with_row_growing_south():
    assert ACTION_NAMES == ("E", "S", "W", "N", "SE", "NE", "SW", "NW")
    compass = {"E": (0, 1), "S": (1, 0), "W": (0, -1), "N": (-1, 0)}
    for name, delta in zip(ACTION_NAMES, ACTION_DELTAS.tolist()):
        expected = tuple(sum(compass[part][i] for part in name) for i in range(2))
        assert tuple(delta) == expected


@pytest.mark.parametrize(
    ("cost", "message"),
    [
        (np.ones(5), "2-D"),
        (np.ones((0, 4)), "empty"),
        (np.array([["a", "b"]]), "numbers"),
        (np.ones((2, 2), dtype=bool), "numbers"),
        (np.array([[1.0, np.nan]]), "NaN"),
        (np.array([[1.0, -np.inf]]), "-inf"),
        (np.array([[1.0, 0.5]]), ">= 1"),
    ],
)
def test_bad_cost_grids_are_rejected_with_the_reason(cost, message):
    with pytest.raises(TerrainError, match=message):
        Terrain(cost)


def test_image_must_match_the_grid_and_cell_size():
    with pytest.raises(TerrainError, match="needs 8x12"):
        Terrain(np.ones((2, 3)), image=np.zeros((1, 8, 8)), cell_px=4)
    with pytest.raises(TerrainError, match="NaN"):
        Terrain(np.ones((2, 3)), image=np.full((8, 12), np.nan), cell_px=4)
    with pytest.raises(TerrainError, match="cell_px"):
        Terrain(np.ones((2, 3)), cell_px=0)
    assert Terrain(np.ones((2, 3)), image=np.zeros((2, 8, 12)), cell_px=4).image.shape == (2, 8, 12)


class _NotedTerrain(Terrain):
    """A subclass with an attribute of its own, set after the fields (a pickle must keep both)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "note", "kept")


def test_a_terrain_subclass_keeps_its_type_and_attributes_through_pickling_and_copying():
    t = _NotedTerrain(np.ones((2, 3)))
    for clone in (pickle.loads(pickle.dumps(t)), copy.deepcopy(t)):
        assert type(clone) is _NotedTerrain and clone.note == "kept" and not clone.cost.flags.writeable


def test_terrain_is_read_only_and_defaults_its_image_to_the_obstacle_map():
    cost = np.array([[1.0, np.inf], [2.0, 1.0]])
    t = Terrain(cost, spec={"generator": "hand"})
    with pytest.raises(ValueError):
        t.cost[0, 0] = 5.0
    cost[0, 0] = 9.0
    assert t.cost[0, 0] == 1.0  # the terrain holds its own copy
    assert t.image.dtype == np.float32 and t.image.tolist() == [[[0.0, 1.0], [0.0, 0.0]]]
    for clone in (pickle.loads(pickle.dumps(t)), copy.deepcopy(t), copy.copy(t)):  # as a worker or a user's copy receives it
        assert np.array_equal(clone.cost, t.cost) and np.array_equal(clone.image, t.image) and clone.spec == t.spec
        for array in (clone.cost, clone.image):
            with pytest.raises(ValueError, match="read-only"):
                array[0, 0] = 0.25
    with pytest.raises(TerrainError, match="JSON"):
        Terrain(np.ones((2, 2)), spec={"bad": object()})


def test_from_obstacles_requires_booleans():
    t = Terrain.from_obstacles(np.array([[True, False]]))
    assert t.cost.tolist() == [[math.inf, 1.0]]
    with pytest.raises(TerrainError, match="boolean"):
        Terrain.from_obstacles(np.array([[0, 1]]))


def test_corner_cutting_is_forbidden_in_both_directions():
    cost = np.ones((2, 2))
    cost[0, 1] = np.inf
    se, nw = 4, 7
    assert not move_allowed(cost, 0, 0, se)
    assert not move_allowed(cost, 1, 1, nw)
    assert path_violation(cost, np.array([[0, 0], [1, 1]])) == "step 0 (0, 0) -> (1, 1) cuts an obstacle corner"
    assert path_violation(cost, np.array([[0, 0], [1, 0], [1, 1]])) is None
    assert "outside" in path_violation(cost, np.array([[0, 0], [0, -1]]))
    assert "8-neighbour" in path_violation(np.ones((3, 3)), np.array([[0, 0], [1, 2]]))


def test_integer_weights_are_symmetric_monotone_and_fit_int64():
    rng = np.random.default_rng(0)
    cost = rng.uniform(1, 50, size=(1024, 1024))
    scale = fixed_point_scale(cost)
    worst = int(edge_weight(50.0, 50.0, 4, scale)) * cost.size
    assert worst < 2**62
    for _ in range(200):
        a, b = rng.uniform(1, 50, size=2)
        assert edge_weight(a, b, 4, scale) == edge_weight(b, a, 4, scale)
        assert edge_weight(a, b + 1e-6, 0, scale) >= edge_weight(a, b, 0, scale)
    with pytest.raises(ValueError, match="too large"):
        fixed_point_scale(np.full((1024, 1024), 1e15))


def test_generator_is_deterministic_and_records_its_spec():
    a = terrain.make("grid-random-v1", size=(20, 30), density=0.3, seed=4)
    b = terrain.make("grid-random-v1", size=(20, 30), density=0.3, seed=4)
    c = terrain.make("grid-random-v1", size=(20, 30), density=0.3, seed=5)
    assert a.shape == (20, 30)
    assert np.array_equal(a.cost, b.cost) and not np.array_equal(a.cost, c.cost)
    assert a.spec == {
        "generator": "grid-random-v1",
        "params": {"size": [20, 30], "density": 0.3, "cost_range": [1.0, 1.0]},
        "seed": 4,
    }
    rebuilt = terrain.make(a.spec["generator"], seed=a.spec["seed"], **a.spec["params"])
    assert np.array_equal(rebuilt.cost, a.cost)
    assert 0.25 < (~a.free).mean() < 0.35


def test_generator_errors_name_the_problem():
    with pytest.raises(TerrainError, match="did you mean grid-random-v1"):
        terrain.make("grid-randm-v1", seed=0)
    with pytest.raises(TerrainError, match="no parameter 'densty'"):
        terrain.make("grid-random-v1", densty=0.2, seed=0)
    with pytest.raises(TerrainError, match="density"):
        terrain.make("grid-random-v1", density=1.5, seed=0)
    with pytest.raises(TerrainError, match="seed"):
        terrain.make("grid-random-v1", seed=-1)
