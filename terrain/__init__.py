"""Maps and what a rover sees: the grid model, the move rule and generators.

This layer imports nothing else of roverbench.
"""

from . import gridmaps, mars, movingai_crops  # noqa: F401  (importing them registers their generators)
from .generators import available_generators, make, register_generator
from .grid import Cell, Terrain, TerrainError, as_cell, as_cells
from .loaders import TerrainFileError, load_occupancy, load_orbital
from .moves import (
    ACTION_DELTAS,
    ACTION_LENGTHS,
    ACTION_NAMES,
    N_ACTIONS,
    largest_region,
    move_graph,
    path_cost,
    path_violation,
)
from .movingai import Scenarios, load_movingai, read_scenarios
from .perception import obstacle_recovery, perceive

__all__ = [
    "ACTION_DELTAS",
    "ACTION_LENGTHS",
    "ACTION_NAMES",
    "N_ACTIONS",
    "Cell",
    "Terrain",
    "TerrainError",
    "Scenarios",
    "TerrainFileError",
    "as_cell",
    "as_cells",
    "available_generators",
    "largest_region",
    "load_movingai",
    "load_occupancy",
    "load_orbital",
    "make",
    "move_graph",
    "obstacle_recovery",
    "path_cost",
    "path_violation",
    "perceive",
    "read_scenarios",
    "register_generator",
]
