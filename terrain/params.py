"""Checks for generator parameters, so every generator rejects bad values with the same wording."""

from __future__ import annotations

import math

import numpy as np

from .grid import TerrainError


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, bool)


def number_pair(value: object, name: str, low: float, high: float) -> tuple[float, float]:
    """A ``(low, high)`` range (tuple or JSON list) inside ``[low, high]``, as floats."""
    pair = tuple(value) if isinstance(value, (tuple, list)) else ()
    if len(pair) != 2 or not all(_is_number(v) for v in pair):
        raise TerrainError(f"{name} must be a pair of numbers (low, high); got {value!r}")
    lo, hi = float(pair[0]), float(pair[1])
    if not low <= lo <= hi <= high:
        raise TerrainError(f"{name} must satisfy {low:g} <= low <= high <= {high:g}; got {value!r}")
    return lo, hi


def positive_number(value: object, name: str, allow_zero: bool = False) -> float:
    """A finite number > 0 (or >= 0 with ``allow_zero``), as a float."""
    if not _is_number(value) or not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise TerrainError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number; got {value!r}")
    return float(value)
