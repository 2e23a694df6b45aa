"""What runs inside a worker process: build a planner, warm it up, run one task, measure it.

A worker serves one planner configuration: it builds the planner once, from
the class's import path, and warms it up with one untimed call on its first
task's map (one rover).  That first call absorbs importing, weight loading, JIT cache loading
and CUDA context creation; it is reported as the task's ``init_seconds`` and
kept out of setup and planning times.

Every planner gets the same thread budget (``threads``, 1 by default): the
environment caps OpenMP and BLAS, numba is told directly, and torch, which
may have read the environment before the cap (a planner imported it), gets
``torch.set_num_threads`` after its planner's warm-up call.  The CPU time of the
planner's call (all threads of the worker) is measured beside its wall
time, so that a task that waited for a CPU shows: its wall time is far
above its CPU time.  Planners tagged ``out_of_process`` work in other
processes, whose CPU time the worker cannot see; theirs is not recorded.

Peak memory is the process's resident set high-water mark, reset at the
start of each task where Linux allows it (``/proc/self/clear_refs``), else the
lifetime peak; the CUDA peak comes from torch when the planner used CUDA.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import signal
import sys
import time
import traceback
from collections.abc import Mapping
from dataclasses import replace
from multiprocessing.connection import Connection

import numpy as np

from compare.execution.tasks import DONE, ERROR, Task, TaskResult
from planners import STATUSES, Plan, Planner, RoverBatch, Status
from planners.base import PREFIX_MOVES
from planners.child_processes import die_with_parent
from planners.plan import CODE
from terrain import Terrain

#: Set beside PYTHONSAFEPATH by the executor that started the fork server (which imports this module), so the
#: server, and every worker forked from it, drop both again: they were for the server's start-up only.
SAFE_PATH_MARKER = "ROVERBENCH_SAFE_PATH_ADDED"
if os.environ.pop(SAFE_PATH_MARKER, None):
    os.environ.pop("PYTHONSAFEPATH", None)

#: rss_method values: the peak since this task started, or the process's lifetime peak.
RSS_TASK = "task"
RSS_PROCESS = "process"


def _reset_peak_rss() -> str:
    try:
        with open("/proc/self/clear_refs", "w") as handle:
            handle.write("5")
        return RSS_TASK
    except OSError:
        return RSS_PROCESS


def _peak_rss(method: str) -> int | None:
    if method == RSS_TASK:
        with open("/proc/self/status") as handle:
            for line in handle:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak if sys.platform == "darwin" else peak * 1024


def _cuda() -> object | None:
    """torch's CUDA module when this process has initialised CUDA, else None."""
    torch = sys.modules.get("torch")
    if torch is None or not torch.cuda.is_available() or not torch.cuda.is_initialized():
        return None
    return torch.cuda


def _value_map(planner: Planner, world: Terrain, goal: tuple[int, int]) -> tuple[np.ndarray | None, str]:
    hook = getattr(planner, "value_map", None)
    if not callable(hook):
        return None, ""
    try:
        values = np.asarray(hook(world, goal), dtype=np.float32)
    except Exception as error:
        return None, f"value_map failed: {type(error).__name__}: {error}"
    if values.shape != world.shape:
        return None, f"value_map returned shape {values.shape}, not the map's {world.shape}"
    return values, ""


class MalformedPlan(Exception):
    """A planner returned something the harness cannot score or store."""


def plan_problem(plan: object, rovers: int) -> str:
    """What is wrong with a planner's answer for ``rovers`` starts, or '' (checked in the worker, before it travels).

    Reads the arrays only -- a handful of vectorised checks, whatever K is.
    """
    if not isinstance(plan, Plan):
        return f"plan() returned {type(plan).__name__}, not a planners.Plan"
    batch = plan.batch
    if not isinstance(batch, RoverBatch):
        return f"Plan.batch is {type(batch).__name__}, not a planners.RoverBatch"
    for name in ("setup_seconds", "planning_seconds"):
        value = getattr(plan, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 <= value < float("inf")):
            return f"Plan.{name} is {value!r}, not a finite number of seconds >= 0"
    prefix = plan.prefix_seconds
    if prefix is not None and (isinstance(prefix, bool) or not isinstance(prefix, (int, float)) or not 0 <= prefix < np.inf):
        return f"Plan.prefix_seconds is {prefix!r}, not None or a finite number of seconds >= 0"
    if isinstance(plan.setup_expansions, bool) or not isinstance(plan.setup_expansions, (int, np.integer)) or plan.setup_expansions < 0:
        return f"Plan.setup_expansions is {plan.setup_expansions!r}, not a count"
    if not isinstance(plan.device, str):
        return f"Plan.device is {type(plan.device).__name__}, not text"
    if not isinstance(plan.any_angle, (bool, np.bool_)):
        return f"Plan.any_angle is {plan.any_angle!r}, not True or False"
    arrays = {"starts": (batch.starts, (rovers, 2)), "codes": (batch.codes, (rovers,)), "costs": (batch.costs, (rovers,)),
              "offsets": (batch.offsets, (rovers + 1,)), "expansions": (batch.expansions, (rovers,)),
              "samples": (batch.samples, (rovers,))}  # fmt: skip
    for name, (array, shape) in arrays.items():
        if not isinstance(array, np.ndarray) or array.shape != shape:
            return f"RoverBatch.{name} has shape {getattr(array, 'shape', None)}, not {shape} for {rovers} rovers"
    if not np.issubdtype(batch.codes.dtype, np.integer) or not ((batch.codes >= 0) & (batch.codes < len(STATUSES))).all():
        return "RoverBatch.codes holds values that are not status codes"
    offsets = batch.offsets
    if not np.issubdtype(offsets.dtype, np.integer) or offsets[0] != 0 or (np.diff(offsets) < 0).any():
        return "RoverBatch.offsets is not a non-decreasing integer array starting at 0"
    if not np.issubdtype(batch.costs.dtype, np.floating):
        return f"RoverBatch.costs has dtype {batch.costs.dtype}, not floating point"
    solved = batch.codes == CODE[Status.SOLVED]
    if not (np.isfinite(batch.costs[solved]) & (batch.costs[solved] >= 0)).all():
        return "RoverBatch.costs holds a cost of a solved rover that is not a finite number >= 0"
    points = batch.points
    if not isinstance(points, np.ndarray) or points.ndim != 2 or points.shape[1] != 2 or len(points) != offsets[-1]:
        return f"RoverBatch.points has shape {getattr(points, 'shape', None)}; offsets say ({int(offsets[-1])}, 2)"
    if not (np.issubdtype(points.dtype, np.integer) or np.issubdtype(points.dtype, np.floating)) or not np.isfinite(points).all():
        return "RoverBatch.points holds values that are not finite numbers"
    for name in ("expansions", "samples"):
        counts = getattr(batch, name)
        if not np.issubdtype(counts.dtype, np.integer) or (counts < 0).any():
            return f"RoverBatch.{name} holds values that are not counts"
    if not isinstance(batch.messages, Mapping):
        return f"RoverBatch.messages is {type(batch.messages).__name__}, not a mapping of rover index to text"
    return ""


def _plain_messages(plan: Plan) -> Plan:
    """The plan with its messages as a plain dict of int -> str (a planner may make them lazily; they are read here, off its clock)."""
    messages = {}
    for rover, message in plan.batch.messages.items():
        if isinstance(rover, bool) or not isinstance(rover, (int, np.integer)) or not isinstance(message, str):
            raise MalformedPlan(f"RoverBatch.messages maps {rover!r} to {type(message).__name__}, not a rover index to text")
        messages[int(rover)] = message
    return replace(plan, batch=replace(plan.batch, messages=messages))


def match_torch_threads(threads: int) -> None:
    """Give torch the worker's thread budget, if a planner has imported it (its default is one thread per core)."""
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def run_task(task: Task, planners_built: dict[str, Planner], threads: int = 1) -> TaskResult:
    """Run one task; an exception from the planner becomes an ERROR result with its traceback."""
    started = time.perf_counter()
    world = task.terrain
    init_seconds = 0.0
    try:
        planner = planners_built.get(task.spec.label)
        if planner is None:
            began = time.perf_counter()
            planner = task.spec.build(task.device)
            planner.plan(world, task.goal, task.starts[:1], task.budget, task.seed)
            match_torch_threads(threads)  # after the warm-up call: a planner may import torch only there
            init_seconds = time.perf_counter() - began
            planners_built[task.spec.label] = planner
        method = _reset_peak_rss()
        cuda = _cuda()
        if cuda is not None:
            cuda.reset_peak_memory_stats()
        # Only a path_prefix planner is asked to time its first moves (a plugin's own plan() may not take the keyword).
        timing = {"prefix_moves": PREFIX_MOVES} if "path_prefix" in planner.tags else {}
        call_started, cpu_started = time.perf_counter(), time.process_time()
        plan = planner.plan(world, task.goal, task.starts, task.budget, task.seed, **timing)
        cpu_seconds = None if "out_of_process" in planner.tags else time.process_time() - cpu_started
        call_seconds = time.perf_counter() - call_started
        peak = _peak_rss(method)
        problem = plan_problem(plan, len(task.starts))
        if problem:
            raise MalformedPlan(problem)
        plan = _plain_messages(plan)
        cuda = _cuda()
        cuda_peak = int(cuda.max_memory_allocated()) if cuda is not None else None
    except Exception as error:
        return TaskResult(
            ERROR,
            message=f"{type(error).__name__}: {error}",
            detail=traceback.format_exc(),
            init_seconds=init_seconds,
            worker_pid=os.getpid(),
            worker_seconds=time.perf_counter() - started,
        )
    values, note = _value_map(planner, world, task.goal) if task.want_value_map else (None, "")
    return TaskResult(
        DONE,
        plan,
        detail=note,
        init_seconds=init_seconds,
        peak_rss_bytes=peak,
        rss_method=method,
        cuda_peak_bytes=cuda_peak,
        worker_pid=os.getpid(),
        worker_seconds=time.perf_counter() - started,
        call_seconds=call_seconds,
        cpu_seconds=cpu_seconds,
        value_map=values,
    )


def limit_threads(threads: int) -> None:
    """Cap the thread pools a planner may start (OpenMP, BLAS, numba) at ``threads``.

    Workers run side by side; a library that starts one thread per core in each
    of them oversubscribes the CPUs (a CNN forward pass ran 4x slower on two
    cores shared by two workers).  Limits the user has set are kept.
    """
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, str(threads))
    if "fork" in multiprocessing.get_all_start_methods():
        # numba's thread launch makes a lock of the default context; in a worker that is the fork server's, whose
        # named semaphores outlive the worker ("leaked semaphore objects" at exit). A fork lock is unlinked at once.
        multiprocessing.set_start_method("fork", force=True)
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


def serve(connection: Connection, threads: int) -> None:
    """Worker main loop: receive tasks, send results, stop on None or a closed pipe.

    The worker leads its own process group (so the executor can kill it with
    any processes it started), ignores Ctrl-C, which the main process handles,
    and lets its planner use ``threads`` threads.  A pipe that breaks (the main
    process was killed or interrupted) ends the worker quietly: there is no one
    left to read a traceback.
    """
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    limit_threads(threads)
    planners_built: dict[str, Planner] = {}
    while True:
        try:
            task = connection.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        result = run_task(task, planners_built, threads)
        try:
            connection.send(result)
        except OSError:
            return
        except Exception as error:  # e.g. a plan that cannot be pickled
            connection.send(TaskResult(ERROR, message=f"the result could not be sent back: {type(error).__name__}: {error}"))
