"""Map generators behind versioned ids: ``terrain.make("grid-random-v1", ...)``.

An id names exactly what it produces: when a generator's output for the same
parameters and seed changes, its version goes up, so results computed on an
old id stay comparable.  Every generator takes a ``seed`` and is a pure
function of its parameters.
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .grid import Terrain, TerrainError
from .params import in_range, number_pair


@dataclass(frozen=True)
class GeneratorSpec:
    id: str
    function: Callable[..., Terrain]
    description: str
    family: Callable[[dict, int], str] | None = None


_GENERATORS: dict[str, GeneratorSpec] = {}
#: The largest map a generator makes (10 000 x 10 000, the loaders' pixel limit): beyond it a typo in
#: ``size`` would ask for terabytes rather than fail.
MAX_CELLS = 100_000_000


def register_generator(
    id: str, description: str, family: Callable[[dict, int], str] | None = None
) -> Callable[[Callable[..., Terrain]], Callable[..., Terrain]]:
    """Decorator: make a generator function available under a versioned id.

    ``family(params, seed)``, when given, names the family of the map those
    recorded parameters and seed make, without making it: a dataset of one
    generator that mixes families (crops of several real maps) reports them
    apart.
    """
    if not id.rsplit("-v", 1)[-1].isdigit():
        raise ValueError(f"generator id {id!r} must end in a version, like 'name-v1'")

    def decorate(function: Callable[..., Terrain]) -> Callable[..., Terrain]:
        _GENERATORS[id] = GeneratorSpec(id, function, description, family)
        return function

    return decorate


def map_family(id: str, params: dict, seed: int) -> str:
    """The family label of the map generator ``id`` makes from ``params`` and ``seed``: its own, or else the id."""
    spec = _GENERATORS.get(id)
    return spec.family(params, seed) if spec is not None and spec.family is not None else id


def available_generators() -> dict[str, str]:
    """Generator ids with their one-line descriptions."""
    return {id: spec.description for id, spec in sorted(_GENERATORS.items())}


def make(id: str, *, seed: int, **params: Any) -> Terrain:
    """Generate a map by id; unknown ids and parameters fail with suggestions.

    ``spec["params"]`` records every parameter with its default; a generator
    that resolves one (movingai-crops-v1 pins its files by sha256) returns
    the resolved values under its own spec's ``"params"``, and those are
    recorded instead, so the spec rebuilds the same map.
    """
    if id not in _GENERATORS:
        close = difflib.get_close_matches(id, list(_GENERATORS), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else f"; known: {', '.join(sorted(_GENERATORS))}"
        raise TerrainError(f"unknown terrain generator {id!r}{hint}")
    function = _GENERATORS[id].function
    accepted = set(inspect.signature(function).parameters) - {"rng"}
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise TerrainError(f"{id} has no parameter {', '.join(map(repr, unknown))}; it takes {', '.join(sorted(accepted))}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise TerrainError(f"seed must be a non-negative integer; got {seed!r}")
    bound = inspect.signature(function).bind_partial(**params)
    bound.apply_defaults()
    arguments = {k: v for k, v in bound.arguments.items() if k != "rng"}
    terrain = function(rng=np.random.default_rng(int(seed)), **arguments)
    extras = dict(terrain.spec)
    spec = {"generator": id, "params": _jsonable({**arguments, **extras.pop("params", {})}), "seed": int(seed)}
    return Terrain(terrain.cost, terrain.image, terrain.cell_px, terrain.meters_per_cell, {**spec, **extras})


def grid_shape(size: int | tuple[int, int] | list[int]) -> tuple[int, int]:
    """A map size given as one side or (rows, cols), of at most :data:`MAX_CELLS` cells (or pixels)."""
    shape = (size, size) if isinstance(size, (int, np.integer)) else tuple(size) if isinstance(size, (tuple, list)) else ()
    sides = all(isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s >= 1 for s in shape)
    if len(shape) != 2 or not sides:
        raise TerrainError(f"size must be a positive integer or (rows, cols); got {size!r}")
    rows, cols = int(shape[0]), int(shape[1])
    if rows * cols > MAX_CELLS:
        raise TerrainError(f"size {rows}x{cols} is above the generators' limit of {MAX_CELLS:,} cells")
    return rows, cols


def _jsonable(params: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in params.items()}


@register_generator("grid-random-v1", "independent random obstacle cells, optional random cell costs")
def grid_random(
    rng: np.random.Generator,
    size: int | tuple[int, int] = 64,
    density: float = 0.25,
    cost_range: tuple[float, float] = (1.0, 1.0),
) -> Terrain:
    """Each cell is an obstacle with probability ``density``; free cells cost
    uniformly in ``cost_range`` (``(1, 1)``: a uniform grid)."""
    shape = grid_shape(size)
    density = in_range(density, "density", 0.0, 1.0, open_high=True)
    low, high = number_pair(cost_range, "cost_range", 1.0)
    blocked = rng.random(shape) < density
    costs = low + (high - low) * rng.random(shape) if high > low else np.full(shape, float(low))
    return Terrain(np.where(blocked, np.inf, costs))
