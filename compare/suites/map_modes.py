"""Which map the planners see: the ground truth (``oracle``) or the map ``terrain.perceive`` estimates from the image.

Metrics are always computed on the ground truth (:mod:`compare.results.metrics`);
the mode only changes the map handed to the planners.  A module of its own so
that every source of suites can name the modes without importing the registry.
"""

ORACLE = "oracle"
PERCEIVED = "perceived"
MAP_MODES = (ORACLE, PERCEIVED)
