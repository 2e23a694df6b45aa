"""Which map the planners see: the ground truth (``oracle``) or the map ``terrain.perceive`` estimates from the image.

Metrics are always computed on the ground truth (:mod:`compare.results.metrics`);
the mode only changes the map handed to the planners.  A module of its own so
that every source of suites can name the modes without importing the registry.
"""

from __future__ import annotations

from collections.abc import Iterable

ORACLE = "oracle"
PERCEIVED = "perceived"
MAP_MODES = (ORACLE, PERCEIVED)
#: What a planner tagged ``learned`` plans from in either mode: the image (its rollouts run on the true map).
IMAGE = "image"


def map_seen(map_mode: str, tags: Iterable[str]) -> str:
    """What a planner with ``tags`` plans on in a run of ``map_mode``: the mode's map (:data:`ORACLE` or
    :data:`PERCEIVED`), or :data:`IMAGE` for a learned planner, which is handed the true map to roll out on."""
    return IMAGE if "learned" in tags else map_mode
