"""The wire between the OMPL planners and their worker processes: requests, replies and the three control messages.

Both sides import this module and nothing else of each other: the parent
side (:mod:`planners.ompl.process`) sends :class:`Job` objects, the OMPL side
(:mod:`planners.ompl.server`, :mod:`planners.ompl.worker`) answers with
:class:`Reply` objects.  Messages travel pickled over
``multiprocessing.connection`` pipes between our own processes, never to disk.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Control messages from the parent to a fork server: fork a worker; are you ready?; and the answer to both.
OPEN = "open"
PING = "ping"
READY = "ready"


@dataclass(frozen=True, eq=False)
class Job:
    """One request to a worker.

    ``kind`` is 'solve' (single query), 'roadmap' / 'query' (PRM*) or 'rates'
    (validity checks per second).  Points are (x, y).  ``iterations`` is the
    count budget in the planner's own unit; ``seconds`` a wall-time budget,
    counted from the moment the forked worker reported ready.
    """

    kind: str
    cost: np.ndarray
    goal: tuple[float, float]
    start: tuple[float, float] | None = None
    ompl_class: str = ""
    ompl_params: dict[str, Any] = field(default_factory=dict)
    margin: float = 0.05
    iterations: int | None = None
    seconds: float | None = None
    seed: int | None = None
    simplify: bool = False
    open_ended: bool = False  # time budget only: FMT* may add samples beyond ``iterations`` until the deadline
    deadline: float | None = None  # time.monotonic() value, set by Session.submit


@dataclass(frozen=True, eq=False)
class Reply:
    """What a worker sends back: outcome 'exact', 'approximate', 'none' or 'error'."""

    outcome: str
    waypoints: np.ndarray
    iterations: int
    seconds: float
    simplified: bool
    state_checks: int = 0
    motion_checks: int = 0
    error: str = ""
    rates: dict[str, float] = field(default_factory=dict)


def error_reply(message: str) -> Reply:
    return Reply("error", np.empty((0, 2)), 0, 0.0, False, error=message)
