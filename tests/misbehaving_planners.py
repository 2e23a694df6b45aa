"""Planners that return what no planner should: the harness must record each as that task's failure.

Each subclasses Dijkstra and corrupts one field of an otherwise correct
answer, the way a buggy or hostile plugin could.  They live in a module so
that worker processes can import them by path (``planners.register(name,
"misbehaving_planners:Class")``).
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import replace

import numpy as np

from planners.dijkstra import DijkstraPlanner


class _Corrupting(DijkstraPlanner):
    """Plans correctly, then returns whatever the subclass's ``corrupt(plan)`` makes of the Plan."""

    def plan(self, terrain, goal, starts, budget=None, seed=None, **timing):
        return self.corrupt(super().plan(terrain, goal, starts, budget, seed, **timing))


class ReturnsNone(_Corrupting):
    def corrupt(self, plan):
        return None


class ReturnsText(_Corrupting):
    def corrupt(self, plan):
        return "a plan, honestly"


class NoBatch(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, batch=None)


class NoneRover(_Corrupting):
    """Per-rover answers with a hole: the batch's arrays are replaced by lists holding None."""

    def corrupt(self, plan):
        return replace(plan, batch=replace(plan.batch, costs=[None] * len(plan)))


class TextExpansions(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, batch=replace(plan.batch, expansions=np.array(["lots"] * len(plan), dtype=object)))


class TextSeconds(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, setup_seconds="fast")


class NanSeconds(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, planning_seconds=float("nan"))


class NegativeSeconds(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, setup_seconds=-1.0)


class BananaStatus(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, batch=replace(plan.batch, codes=np.full(len(plan), 99, dtype=np.int8)))


class NanCost(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, batch=replace(plan.batch, costs=np.full(len(plan), np.nan)))


class FewerRovers(_Corrupting):
    def corrupt(self, plan):
        batch = plan.batch
        return replace(plan, batch=replace(batch, codes=batch.codes[:-1]))


class TextDevice(_Corrupting):
    def corrupt(self, plan):
        return replace(plan, device=["cuda"], setup_expansions="many")


class KillsForkServer(DijkstraPlanner):
    """SIGKILLs its worker's parent, the fork server, as the OOM killer could; then waits to be killed too."""

    def setup(self, terrain, goal, budget, seed):
        os.kill(os.getppid(), signal.SIGKILL)
        time.sleep(30)


class BrokenAvailabilityCheck(DijkstraPlanner):
    """Its check of what it needs fails itself, as a plugin's probe for a missing runtime can."""

    @classmethod
    def unavailable_reason(cls) -> str:
        raise ModuleNotFoundError("No module named 'missing_gpu_runtime'")


class NotAPlanner:
    """A class a registration can point to by mistake."""
