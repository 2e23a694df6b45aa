"""Checks for generator parameters, so every generator rejects bad values with the same wording."""

from __future__ import annotations

import math

import numpy as np

from .grid import TerrainError


def _is_finite_number(value: object) -> bool:
    """A real number (not a bool) that a float holds finitely (an int of 400 digits does not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def number_pair(value: object, name: str, low: float, high: float = math.inf) -> tuple[float, float]:
    """A ``(low, high)`` range (tuple or JSON list) of finite numbers inside ``[low, high]``, as floats."""
    pair = tuple(value) if isinstance(value, (tuple, list)) else ()
    if len(pair) != 2 or not all(_is_finite_number(v) for v in pair):
        raise TerrainError(f"{name} must be a pair of finite numbers (low, high); got {value!r}")
    lo, hi = float(pair[0]), float(pair[1])
    if not low <= lo <= hi <= high:
        bounds = f"{low:g} <= low <= high" + (f" <= {high:g}" if math.isfinite(high) else "")
        raise TerrainError(f"{name} must satisfy {bounds}; got {value!r}")
    return lo, hi


def in_range(value: object, name: str, low: float, high: float, open_low: bool = False, open_high: bool = False) -> float:
    """A finite number between ``low`` and ``high`` (each end included unless opened), as a float."""
    inside = _is_finite_number(value)
    inside = inside and (low < value if open_low else low <= value) and (value < high if open_high else value <= high)
    if not inside:
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
        raise TerrainError(f"{name} must be a number in {interval}; got {value!r}")
    return float(value)


def flag(value: object, name: str) -> bool:
    """A true/false switch; anything else (1, "no", None) is refused rather than read by its truthiness."""
    if not isinstance(value, (bool, np.bool_)):
        raise TerrainError(f"{name} must be true or false; got {value!r}")
    return bool(value)


def positive_number(value: object, name: str, allow_zero: bool = False) -> float:
    """A finite number > 0 (or >= 0 with ``allow_zero``), as a float."""
    if not _is_finite_number(value) or value < 0 or (value == 0 and not allow_zero):
        raise TerrainError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number; got {value!r}")
    return float(value)


def positive_integer(value: object, name: str) -> int:
    """An integer from 1 to 2**63 - 1 (not a bool, not a float that happens to be whole), as an int."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value < 2**63:
        raise TerrainError(f"{name} must be a positive integer; got {value!r}")
    return int(value)
