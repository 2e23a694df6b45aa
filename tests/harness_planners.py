"""Deliberately broken and special planners for the harness tests.

They live in a module (not in a test function) so that worker processes can
import them by path; tests register them with ``planners.register(name,
"harness_planners:Class")``.
"""

from __future__ import annotations

import ctypes
import os
import signal
import time
from dataclasses import replace

import numpy as np

from planners.dijkstra import DijkstraPlanner, cost_to_go


class CrashPlanner(DijkstraPlanner):
    """Segfaults its process in setup, as a planner with a bug in native code would."""

    name = "crash"

    def setup(self, terrain, goal, budget, seed):
        ctypes.string_at(0)  # reads address 0: SIGSEGV


class HangPlanner(DijkstraPlanner):
    """Never returns from setup."""

    name = "hang"

    def setup(self, terrain, goal, budget, seed):
        while True:
            time.sleep(0.05)


class RaisePlanner(DijkstraPlanner):
    """Raises from setup on every call."""

    name = "raise"

    def setup(self, terrain, goal, budget, seed):
        raise RuntimeError("deliberately broken planner")


class SlowPlanner(DijkstraPlanner):
    """Dijkstra that sleeps ``delay`` seconds in every setup (to be killed mid-run)."""

    name = "slow"

    def __init__(self, *, delay: float = 0.25) -> None:
        if not (isinstance(delay, (int, float)) and not isinstance(delay, bool) and 0.0 <= delay <= 60.0):
            raise ValueError(f"delay must be a number of seconds in [0, 60]; got {delay!r}")
        self.delay = delay

    def setup(self, terrain, goal, budget, seed):
        time.sleep(self.delay)
        return super().setup(terrain, goal, budget, seed)


class ValueMapPlanner(DijkstraPlanner):
    """Dijkstra exposing the ``value_map`` hook (minus the exact cost-to-go, like a learned value)."""

    name = "valued"

    def value_map(self, terrain, goal):
        field = cost_to_go(terrain, goal).cost
        return np.where(np.isfinite(field), -field, np.nan)


class ThreadsPlanner(DijkstraPlanner):
    """Dijkstra that reports, in every rover's message, the thread limit its worker set."""

    name = "threads"

    def solve_batch(self, state, starts, budget, seeds):
        batch = super().solve_batch(state, starts, budget, seeds)
        return replace(batch, messages=dict.fromkeys(range(len(batch)), f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}"))


class KillHostPlanner(DijkstraPlanner):
    """SIGKILLs the process that started its worker's fork server: under the Ray executor, the Ray actor (never run it locally)."""

    name = "kill_host"

    def setup(self, terrain, goal, budget, seed):
        with open(f"/proc/{os.getppid()}/stat") as handle:
            host = int(handle.read().rsplit(")", 1)[1].split()[1])  # field 4, the fork server's parent
        os.kill(host, signal.SIGKILL)
        time.sleep(60)


class IdlePlanner(DijkstraPlanner):
    """Waits 0.2 s without using the CPU in every timed call, as a planner starved of a CPU would."""

    name = "idle"

    def setup(self, terrain, goal, budget, seed):
        time.sleep(0.2)
        return super().setup(terrain, goal, budget, seed)


class TorchThreadsPlanner(DijkstraPlanner):
    """Imports torch and reports, in every rover's message, how many threads torch would use."""

    name = "torch_threads"

    def plan(self, terrain, goal, starts, budget=None, seed=0, **kwargs):
        import torch

        plan = super().plan(terrain, goal, starts, budget, seed, **kwargs)
        threads = f"torch threads {torch.get_num_threads()}"
        return replace(plan, batch=replace(plan.batch, messages={i: threads for i in range(len(starts))}))
