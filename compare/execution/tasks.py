"""What the runner hands an executor (`Task`) and what comes back (`TaskResult`).

Both are plain data, so any executor (a local process pool now, a cluster
later) can ship them; nothing in metrics or storage depends on how a task ran.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners import Budget, Plan, PlannerSpec
from terrain import Terrain

#: How a task ended, as stored in ``runs.status``.
DONE = "done"  # the planner returned a Plan
ERROR = "error"  # the planner raised an exception
CRASHED = "crashed"  # the worker process died (segfault, os._exit, killed)
TIME_LIMIT = "time_limit"  # no answer within the task's time limit; the worker was killed
TASK_STATUSES = (DONE, ERROR, CRASHED, TIME_LIMIT)


@dataclass(frozen=True)
class TaskKey:
    """Identity of a task: one planner on one (map, goal) with the first ``k`` rovers."""

    planner: str
    map_index: int
    goal_index: int
    k: int


@dataclass(frozen=True, eq=False)
class Task:
    """One ``plan`` call: a planner, the map it sees, a goal and K starts, with limits."""

    key: TaskKey
    spec: PlannerSpec
    terrain: Terrain
    goal: tuple[int, int]
    starts: np.ndarray
    budget: Budget
    seed: int
    time_limit: float
    want_value_map: bool = False
    device: str | None = None  # run context for planners that take a device


@dataclass(frozen=True, eq=False)
class TaskResult:
    """What the worker measured; ``plan`` is None unless ``status`` is DONE."""

    status: str
    plan: Plan | None = None
    message: str = ""
    detail: str = ""
    init_seconds: float = 0.0
    peak_rss_bytes: int | None = None
    rss_method: str = ""
    cuda_peak_bytes: int | None = None
    worker_pid: int = 0
    worker_seconds: float = 0.0
    #: wall time of the timed ``plan`` call, and the worker's CPU time during it (None: the planner works out of process)
    call_seconds: float | None = None
    cpu_seconds: float | None = None
    value_map: np.ndarray | None = None
