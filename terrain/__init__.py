"""Maps and what a rover sees: the grid model, the move rule and generators.

This layer imports nothing else of roverbench.
"""

from .generators import available_generators, make, register_generator
from .grid import Cell, Terrain, TerrainError, as_cell, as_cells
from .moves import ACTION_DELTAS, ACTION_LENGTHS, ACTION_NAMES, N_ACTIONS, move_graph, path_cost, path_violation

__all__ = [
    "ACTION_DELTAS",
    "ACTION_LENGTHS",
    "ACTION_NAMES",
    "N_ACTIONS",
    "Cell",
    "Terrain",
    "TerrainError",
    "as_cell",
    "as_cells",
    "available_generators",
    "make",
    "move_graph",
    "path_cost",
    "path_violation",
    "register_generator",
]
