"""The runner: one experiment = a suite instance x planner configurations x rover counts.

For each map it builds the ground truth, samples the queries once (or reads
them back when resuming), gives every planner the same map and the same
starts, and scores every answer on the ground truth as it arrives.  Each
finished task is committed at once, so the run can stop at any moment and
the same command picks up where it left off.
"""

from __future__ import annotations

import hashlib
import math
import os
import platform
import shlex
import socket
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

import terrain
from compare.execution.executor import Executor, LocalProcessExecutor
from compare.execution.tasks import DONE, ERROR, Task, TaskKey, TaskResult
from compare.results.metrics import MapContext, ScoredRovers, failed_rovers, score_plan
from compare.results.store import Store
from compare.suites.map_modes import IMAGE, PERCEIVED, map_seen
from compare.suites.queries import GoalQueries
from compare.suites.registry import FixedProblems, Suite
from planners import Budget, PlannerSpec, Status
from planners.child_processes import usable_cpus
from planners.seeds import PLANNER_STREAM, int_seed, stream
from planners.versions import package_version
from terrain import Cell, Terrain
from terrain.perception import with_free_goal

#: Maps whose first rovers' paths are stored for the report's figures (a suite may ask for more: :func:`figure_maps`);
#: planners with a ``value_map`` hook are asked for it on these maps, at the goal the path figure draws (smallest K).
SAMPLE_MAPS = 3
SAMPLE_ROVERS = 8


class HarnessError(ValueError):
    """A problem with the run's inputs that the user can fix; the CLI prints it on one line."""


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines one ``compare run``."""

    suite: Suite
    specs: tuple[PlannerSpec, ...]
    maps: int
    rovers: tuple[int, ...]
    seed: int
    budget_s: float | None
    map_mode: str
    workers: int
    out: Path
    command: str = ""
    task_timeout: float | None = None
    #: run context, not identity: the device planners that take one are built for (their own ``device`` parameter wins)
    device: str | None = None
    #: the count budget of each rover query (``planners.Budget.expansions``), the reproducible one; None: no count
    budget_count: int | None = None
    #: threads each worker's planner may use (the same for every planner); recorded with the invocation
    threads: int = 1

    def __post_init__(self) -> None:
        for name in ("budget_s", "task_timeout"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and 0 < value < math.inf):
                raise HarnessError(f"{name} must be a finite number of seconds > 0 or None; got {value!r}")
        count = self.budget_count
        if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 1):
            raise HarnessError(f"budget_count must be a positive integer or None; got {count!r}")

    def key(self) -> dict:
        """What makes two runs the same experiment (planners may be added to an experiment)."""
        return {
            "suite": self.suite.record(),
            "seed": self.seed,
            "maps": self.maps,
            "rovers": list(self.rovers),
            "budget_s": self.budget_s,
            "map_mode": self.map_mode,
            # only when set, so that the experiments stored before the count budget existed still resume
            **({"budget_count": self.budget_count} if self.budget_count is not None else {}),
            # a perceived map's blocked goal is marked free (seen_for_goal); stores from before that rule ended
            # such tasks in an error instead, so they must not resume into this one
            **({"perceived_goal": "free"} if self.map_mode == PERCEIVED else {}),
        }

    def time_limit(self, k: int) -> float:
        """Seconds a task may take before its worker is killed: generous, a guard against hangs."""
        if self.task_timeout is not None:
            return self.task_timeout
        return 600.0 if self.budget_s is None else 60.0 + 3.0 * self.budget_s * (k + 2)


def command_line(planner_list: str, suite: str, maps: int, rovers: tuple[int, ...] | None, seed: int, budget: float | None,
                 map_mode: str, out: Path, budget_count: int | None = None, selection: tuple[str, ...] = ()) -> str:  # fmt: skip
    """The ``compare run`` command that reproduces a configuration, every option written out (stored with the experiment).

    ``rovers`` None: the suite fixes them (scenario files); ``selection``: the words of its problem selection.
    """
    seconds = [] if budget is None else ["--budget", f"{budget:g}"]
    count = [] if budget_count is None else ["--budget-count", str(budget_count)]
    sweep = [] if rovers is None else ["--rovers", ",".join(map(str, rovers))]
    return shlex.join([
        "compare", "run", "--planners", planner_list, "--suite", suite, *selection, "--maps", str(maps), *sweep,
        "--seed", str(seed), *seconds, *count, "--map", map_mode, "--out", str(out),
    ])  # fmt: skip


@dataclass
class RunOutcome:
    """What a run did, with the harness's own time split by phase (for the overhead benchmark)."""

    store: Store
    tasks_skipped: int
    tasks_run: int = 0
    queries_run: int = 0
    wall_s: float = 0.0
    prepare_s: float = 0.0
    score_s: float = 0.0
    store_s: float = 0.0


@dataclass(eq=False)
class _MapWork:
    """One map while it has tasks in flight."""

    truth: Terrain
    seen: Terrain
    context: MapContext
    queries: list[GoalQueries]
    pending: int
    sample_goals: set[int]  # goals whose first rovers' paths are stored (none beyond the suite's figure maps)
    value_goal: int  # the goal whose value maps are stored: the path figure's, on the first SAMPLE_MAPS maps (-1: none)


def versions() -> dict:
    """Versions of roverbench and of the libraries that decide results."""
    return {"python": platform.python_version()} | {
        package: package_version(package) for package in ("roverbench", "numpy", "numba", "scipy", "torch", "ompl")
    }


def host() -> dict:
    """The machine a run used."""
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as handle:
            cpu = next((line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"hostname": socket.gethostname(), "platform": platform.platform(), "cpu": cpu, "cpus": os.cpu_count()}


def map_checksum(world: Terrain) -> str:
    return hashlib.sha256(f"{world.shape}".encode() + np.ascontiguousarray(world.cost).tobytes()).hexdigest()


def perceived_terrain(truth: Terrain) -> Terrain:
    """The map a classical planner gets under ``--map perceived``: costs estimated from the image alone.

    ``terrain.perceive`` reads the image in cells of the map's ``cell_px``, so
    its grid has the map's shape.
    """
    # The slope limit is the rover's, recorded with the map; perception uses the same one.
    limit = truth.spec.get("params", {}).get("max_slope_deg")
    estimate = terrain.perceive(truth.image, cell_px=truth.cell_px, **({"max_slope_deg": limit} if limit else {}))
    return Terrain(estimate.cost, truth.image, truth.cell_px, truth.meters_per_cell, {"perceived": True, "source": truth.spec})


def seen_for_goal(seen: Terrain, goal: Cell) -> Terrain:
    """The map a classical planner gets for one goal: ``seen``, with the goal free where a perceived map blocked it.

    The same goal rule as ``astar-learned-map``'s (``terrain.perception.with_free_goal``): the goal is known
    to be reachable (on the true map it always is free), so a perception that blocks it fails the rovers on
    the way there, not the whole task.
    """
    if np.isfinite(seen.cost[goal]):
        return seen
    return Terrain(with_free_goal(seen.cost, goal), seen.image, seen.cell_px, seen.meters_per_cell, seen.spec)


def task_seed(seed: int, map_index: int, goal_index: int) -> int:
    """The planner seed of a (map, goal): the same for every planner and every K."""
    return int_seed(stream(seed, map_index, PLANNER_STREAM, goal_index))


def figure_maps(suite: Suite) -> int:
    """How many maps, from the first, keep their figure arrays and first rovers' paths: :data:`SAMPLE_MAPS`, or
    what the suite's ``figure_maps`` asks for (a site suite: every tile, for the report's overview of the site)."""
    return getattr(suite, "figure_maps", SAMPLE_MAPS)


def _figure_arrays(truth: Terrain, seen: Terrain) -> dict[str, np.ndarray]:
    arrays = {"cost": truth.cost}
    if truth.cell_px > 1:
        arrays["image"] = truth.image[0]
    if seen is not truth:
        arrays["perceived_cost"] = seen.cost
    return arrays


def figure_goal(queries: list[GoalQueries]) -> int:
    """The goal whose paths a map's figure draws: goal 0, or, for problems read from a file (a scenario file lists
    them from the shortest up, one goal each), the goal of the longest problem."""
    if not queries or queries[0].stated is None:
        return 0
    longest = [float(np.max(np.where(np.isfinite(q.optimum), q.optimum, -1.0))) for q in queries]
    return int(np.argmax(longest))


def _sample_goals(queries: list[GoalQueries], drawn: int) -> set[int]:
    """Goals whose first rovers' paths are stored: every goal of a sampled suite (a few), only the drawn one of a
    problem file (``drawn``, its :func:`figure_goal`: thousands of one-rover goals, whose paths would fill the store)."""
    return set(range(len(queries))) if not queries or queries[0].stated is None else {drawn}


def _sample_paths(result: TaskResult, key: TaskKey, goals: set[int]) -> dict[int, tuple[str, list]]:
    if result.plan is None or key.goal_index not in goals:
        return {}
    batch = result.plan.batch
    points = batch.points
    if points.ndim != 2 or points.shape[1:] != (2,) or not np.issubdtype(points.dtype, np.number):
        return {}
    kind = "waypoints" if result.plan.any_angle else "cells"
    out = {}
    for i in range(min(SAMPLE_ROVERS, len(batch))):
        path = batch.path(i)
        if len(path) and np.isfinite(path).all():
            out[i] = (kind, path.tolist())
    return out


def score_task(work: _MapWork, key: TaskKey, result: TaskResult, seen: str) -> tuple[TaskResult, ScoredRovers]:
    """Per-rover metrics of a task on the ground truth (a task without a plan fails every rover).

    ``seen`` is what the planner planned on (``map_seen``). Every start of a
    task is free on the true map, so where a planner on the perceived map
    called a start INVALID, the perception blocked it: that rover is NO_PLAN,
    a failure to plan and not a bad query, as ``astar-learned-map`` reports the
    same start on its own estimate. A plan the worker's checks let through but
    scoring cannot read is that task's ERROR, never the harness's crash: the
    other tasks must still run.
    """
    queries = work.queries[key.goal_index].take(key.k)
    if result.status == DONE and result.plan is not None:
        try:
            scored = score_plan(work.context, result.plan, queries.starts, queries.optimum)
            return result, _perception_blocked(scored) if seen == PERCEIVED else scored
        except Exception as error:
            message = f"the harness could not score this plan: {type(error).__name__}: {error}"
            result = replace(result, status=ERROR, plan=None, message=message, detail=traceback.format_exc(), value_map=None)
    return result, failed_rovers(result.status, result.message, key.k)


def _perception_blocked(scored: ScoredRovers) -> ScoredRovers:
    """``scored`` with its INVALID rovers (starts the perceived map blocks) made NO_PLAN, saying why."""
    blocked = np.flatnonzero(np.asarray(scored.status) == Status.INVALID.value)
    if not len(blocked):
        return scored
    status, message = list(scored.status), list(scored.message)
    for i in blocked.tolist():
        status[i] = Status.NO_PLAN.value
        message[i] = "the perceived map blocks this start" + (f": {message[i]}" if message[i] else "")
    return replace(scored, status=status, message=message)


#: The most tasks one experiment may hold: its task list lives in memory (split larger sweeps over several --out).
MAX_TASKS = 2_000_000


def goal_tasks(config: RunConfig, map_index: int) -> list[tuple[int, int]]:
    """(goal, K) of every task of one map: each goal with every K of the sweep, or, where the suite fixes
    each goal's rovers (:class:`FixedProblems`), each goal once with all of its rovers."""
    suite = config.suite
    if isinstance(suite, FixedProblems):
        return list(enumerate(suite.rovers_per_goal_of(map_index)))
    return [(g, k) for g in range(suite.goals_per_map) for k in config.rovers]


def _task_count(config: RunConfig) -> tuple[int, str]:
    """The number of tasks, and how it is made up (for the refusal of too many)."""
    suite = config.suite
    if isinstance(suite, FixedProblems):
        goals = sum(len(suite.rovers_per_goal_of(m)) for m in range(config.maps))
        return goals * len(config.specs), f"{goals:,} goals of {config.maps:,} maps x {len(config.specs)} planners"
    tasks = config.maps * suite.goals_per_map * len(config.rovers) * len(config.specs)
    return tasks, f"{config.maps:,} maps x {suite.goals_per_map} goals x {len(config.rovers)} rover counts x {len(config.specs)} planners"  # fmt: skip


def check_limits(config: RunConfig) -> None:
    """Refuse, before any work, a request the suite cannot serve or this machine cannot hold.

    The suite must be usable here; a suite with a finite store of maps or starts (an expert dataset) refuses
    more; the task list must fit :data:`MAX_TASKS`; one task's rovers (queries,
    paths in the worker, in transit and in the main process, metrics) must fit
    the memory available now, estimated on the suite's first map.
    """
    suite = config.suite
    reason = suite.unavailable_reason()
    if reason:
        raise HarnessError(f"suite {suite.id} cannot run here: {reason}")
    if suite.max_maps is not None and config.maps > suite.max_maps:
        raise HarnessError(f"suite {suite.id} has {suite.max_maps} maps; --maps {config.maps} asks for more")
    if suite.max_rovers is not None and max(config.rovers) > suite.max_rovers:
        raise HarnessError(
            f"suite {suite.id} stores {suite.max_rovers} rover starts per goal; --rovers {max(config.rovers)} asks for more"
        )
    tasks, made_of = _task_count(config)
    if tasks > MAX_TASKS:
        raise HarnessError(
            f"this run would hold {tasks:,} tasks ({made_of}); one experiment holds at most {MAX_TASKS:,}: split it over several --out"
        )
    first = suite.terrain(0, config.seed)
    _check_weights_fit(config, first)
    rows, cols = first.shape
    needed = max(config.rovers) * _bytes_per_rover(rows, cols)
    available = available_memory()
    if available is not None and needed > available / 2:
        raise HarnessError(
            f"--rovers {max(config.rovers):,} needs about {needed / 2**30:.1f} GiB for one task on {rows}x{cols} maps; "
            f"this machine has {available / 2**30:.1f} GiB available (at most half of it is used for one task)"
        )


def _check_weights_fit(config: RunConfig, world: Terrain) -> None:
    """Refuse a learned planner whose weights cannot run on the suite's maps (their layout, seen on its first map)."""
    learned = [spec for spec in config.specs if "needs_weights" in spec.tags]
    if not learned:
        return
    from learned.planners import NetworkPlanner
    from learned.weights import WeightsError

    for spec in learned:
        planner = spec.build(config.device)
        try:
            if isinstance(planner, NetworkPlanner):
                planner.check_fits(world)
        except WeightsError as error:
            raise HarnessError(f"planner {spec.label!r} cannot run on suite {config.suite.id}: {error}") from None


def _bytes_per_rover(rows: int, cols: int) -> int:
    """A rover's share of one task's memory: a path of up to rows + cols cells held three times, plus its query and metrics."""
    return 3 * 16 * (rows + cols) + 400


def available_memory() -> int | None:
    """Bytes of memory available to new allocations (Linux's MemAvailable), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


class Runner:
    """Runs one configuration to completion (or interruption) against its store."""

    def __init__(self, config: RunConfig, executor: Executor | None = None, on_task: Callable[[TaskKey, str], None] | None = None):
        check_limits(config)
        self.config = config
        self.executor = executor or LocalProcessExecutor(config.workers, config.threads)
        self.on_task = on_task or (lambda key, status: None)
        self.versions, self.host = versions(), host()
        self.store = Store.create_or_open(config.out, config.key(), config.command, self.versions, self.host)
        self.ids = self.store.planner_ids(config.specs)
        self.work: dict[int, _MapWork] = {}

    def pending(self) -> tuple[list[TaskKey], int]:
        """Tasks still to run, in map order, and the total number of tasks."""
        done = self.store.done_tasks()
        config = self.config
        every = [TaskKey(s.label, m, g, k) for m in range(config.maps) for g, k in goal_tasks(config, m) for s in config.specs]
        return [key for key in every if key not in done], len(every)

    def _prepare(self, map_index: int, tasks: int, outcome: RunOutcome) -> _MapWork:
        started = time.perf_counter()
        config = self.config
        truth = config.suite.terrain(map_index, config.seed)
        checksum = map_checksum(truth)
        stored = self.store.map_checksum(map_index)
        seen = perceived_terrain(truth) if config.map_mode == PERCEIVED else truth
        figured = map_index < figure_maps(config.suite)
        if stored is None:
            queries = config.suite.queries(map_index, truth, config.seed, max(config.rovers))
            self.store.record_map(
                map_index, config.suite.family_of(map_index), truth.spec, truth.shape, truth.cell_px, truth.meters_per_cell,
                float(np.mean(~truth.free)), checksum, _figure_arrays(truth, seen) if figured else {}, queries,
            )  # fmt: skip
        elif stored != checksum:
            raise HarnessError(
                f"map {map_index} of {config.suite.id} differs from the one stored in {config.out}: the generator's output "
                "changed without a version bump, so the stored results are not comparable; use a new --out"
            )
        else:
            queries = self.store.queries(map_index)
        drawn = figure_goal(queries)
        value_goal = drawn if map_index < SAMPLE_MAPS else -1
        work = _MapWork(truth, seen, MapContext.of(truth), queries, tasks, _sample_goals(queries, drawn) if figured else set(), value_goal)
        outcome.prepare_s += time.perf_counter() - started
        return work

    def _tasks(self, todo: list[TaskKey], outcome: RunOutcome) -> Iterator[Task]:
        config = self.config
        specs = {spec.label: spec for spec in config.specs}
        budget = Budget(seconds=config.budget_s, expansions=config.budget_count)
        per_map: dict[int, int] = {}
        for key in todo:
            per_map[key.map_index] = per_map.get(key.map_index, 0) + 1
        for key in todo:
            if key.map_index not in self.work:
                self.work[key.map_index] = self._prepare(key.map_index, per_map[key.map_index], outcome)
            work = self.work[key.map_index]
            queries = work.queries[key.goal_index]
            spec = specs[key.planner]
            # --map applies to classical planners; learned ones read the image and roll out in the true world
            world = work.truth if map_seen(config.map_mode, spec.tags) == IMAGE else seen_for_goal(work.seen, queries.goal)
            yield Task(
                key, spec, world, queries.goal, queries.starts[: key.k], budget,
                task_seed(config.seed, key.map_index, key.goal_index), config.time_limit(key.k),
                want_value_map=key.goal_index == work.value_goal and key.k == min(config.rovers),
                device=config.device,
            )  # fmt: skip

    def _record(self, task: Task, result: TaskResult, outcome: RunOutcome, invocation: int) -> None:
        key = task.key
        work = self.work[key.map_index]
        started = time.perf_counter()
        result, scored = score_task(work, key, result, map_seen(self.config.map_mode, task.spec.tags))
        outcome.score_s += time.perf_counter() - started
        started = time.perf_counter()
        paths = _sample_paths(result, key, work.sample_goals)
        self.store.record_task(key, self.ids[key.planner], task.seed, result, scored, paths, invocation)
        outcome.store_s += time.perf_counter() - started
        outcome.tasks_run += 1
        outcome.queries_run += key.k
        work.pending -= 1
        if work.pending == 0:
            del self.work[key.map_index]
        self.on_task(key, result.status)

    def run(self) -> RunOutcome:
        """Run every pending task; always records how the invocation ended."""
        started = time.perf_counter()
        todo, total = self.pending()
        outcome = RunOutcome(self.store, total - len(todo))
        invocation = self.store.begin_invocation(
            self.config.command, self.config.workers, self.versions, self.host, self.config.threads
        )
        status = "failed"  # an error of the harness itself (e.g. a map that changed under its id)
        try:
            for task, result in self.executor.run(self._tasks(todo, outcome)):
                self._record(task, result, outcome, invocation)
            status = "finished"
        except KeyboardInterrupt:
            status = "interrupted"
            raise
        finally:
            self.executor.close()
            outcome.wall_s = time.perf_counter() - started
            self.store.finish_invocation(invocation, status, outcome.tasks_run)
            if status != "finished":
                self.store.close()  # no outcome reaches the caller: release the directory's lock now
        return outcome


def default_harness_workers() -> int:
    """Workers of a harness run when none are asked for: half the usable CPUs, at least one.

    Not every CPU, unlike a dataset build: the harness measures time, and
    workers that fill every core skew each other's timings.
    """
    return max(1, usable_cpus() // 2)
