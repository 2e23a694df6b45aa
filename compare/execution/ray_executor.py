"""The Ray executor: the harness's tasks on a Ray cluster, with the local executor's promises.

Each of the ``workers`` Ray actors holds ``threads`` CPUs of the cluster (Ray places
them on its nodes) and runs its tasks one at a time through a
:class:`~compare.execution.executor.LocalProcessExecutor` of its own, with one worker
at a time.  That inner executor is what makes a task's outcome the same as
in a local run: a worker process serves one planner configuration, a planner
that raises gives ERROR, a worker that dies gives CRASHED with its signal or
exit code, a task past its time limit gives TIME_LIMIT and its worker is
killed and replaced -- all on the node, by the code a local run uses.

The driver only hands out tasks (preferring an actor that already holds a
warm worker of the task's planner) and collects the results; the
runner, in the driver, scores them and commits each to SQLite as it
arrives, so resumption works as it does locally.  What the inner executor
cannot report -- the actor itself or its node lost -- gives CRASHED with
Ray's account, and the actor is replaced.  :meth:`RayExecutor.close` (also
on Ctrl-C) kills every actor, whose worker processes die with it.
"""

from __future__ import annotations

import signal
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from compare.execution.executor import LocalProcessExecutor, _Lookahead
from compare.execution.ray_cluster import check_cpus, cluster_cpus, connect, import_ray
from compare.execution.tasks import CRASHED, ERROR, Task, TaskResult


class SlotWorker:
    """The body of one Ray actor: ``threads`` CPUs of the cluster, running tasks through a local executor.

    The executor keeps one worker process per planner configuration this
    actor has served (idle ones wait, as in a local run) and runs one task at
    a time, with ``threads`` threads for the planner: the actor holds that many CPUs.
    """

    def __init__(self, threads: int = 1) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver handles Ctrl-C, and then kills this actor
        self.executor = LocalProcessExecutor(1, threads=threads)

    def run(self, task: Task) -> TaskResult:
        [(_, result)] = self.executor.run([task])
        return result


#: Tasks handed to one actor at once: the one it runs and the next, so that it never waits for the driver's round trip.
QUEUE = 2


@dataclass(eq=False)
class _Slot:
    actor: object
    planners: set[str] = field(default_factory=set)  # configurations with a warm worker in this actor
    queue: list[object] = field(default_factory=list)  # result references, in the order the actor runs them


def _died(error: Exception) -> str:
    """Ray's one-line account of a lost actor (its full text goes to the detail)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    reason = next((line for line in lines if line.startswith("The actor is dead")), lines[0] if lines else type(error).__name__)
    return f"the Ray worker was lost: {reason.split(' Some common causes')[0]}"


class RayExecutor:
    """At most ``workers`` tasks at once on a Ray cluster, one per actor, each actor holding ``threads`` CPUs.

    ``address`` None starts a local Ray instance with ``workers`` CPUs for
    the run; ``"auto"`` or ``HOST:PORT`` joins a cluster, and ``workers``
    None then means every CPU it has.  A process already connected to Ray
    keeps its connection.  Each actor is handed its next task before it
    finishes the current one (it runs them in order), which hides the round
    trip to the driver; a task waiting in a lost actor's queue is handed out again.
    """

    def __init__(self, workers: int | None, address: str | None = None, threads: int = 1) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be >= 1; got {workers}")
        self._ray = import_ray()
        self._started = connect(address, workers * threads if workers else None)
        try:
            self.workers = workers or max(1, cluster_cpus() // threads)
            check_cpus(self.workers, threads)
        except BaseException:
            self._disconnect()
            raise
        self.threads = threads
        self._actor_class = self._ray.remote(num_cpus=threads, max_restarts=0, max_task_retries=0)(SlotWorker)
        self._slots = [_Slot(self._actor_class.remote(threads)) for _ in range(self.workers)]
        self._running: dict[object, tuple[_Slot, Task]] = {}  # every task handed to an actor and not yet collected
        self._again: list[Task] = []  # tasks a lost actor never started

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, TaskResult]]:
        ray = self._ray
        pending = _Lookahead(iter(tasks))
        while True:
            self._fill(pending)
            if not self._running:
                return
            pending.peek()  # build the next task (a new map, its queries) while the cluster plans
            ray.wait(list(self._running), num_returns=1)
            ready, _ = ray.wait(list(self._running), num_returns=len(self._running), timeout=0)
            finished = [self._collect(ref) for ref in ready if ref in self._running]  # a lost actor's queue is gone
            self._fill(pending)  # actors get their next task while the caller handles these results
            yield from finished

    def _next(self, pending: _Lookahead) -> Task | None:
        if self._again:
            return self._again.pop(0)
        return pending.take() if pending.peek() is not None else None

    def _fill(self, pending: _Lookahead) -> None:
        """Hand out tasks in order: first to idle actors, then a next one to each busy actor.

        Among the actors with as many tasks, one that already has a warm
        worker for the task's planner is preferred.
        """
        for depth in range(QUEUE):
            while slots := [slot for slot in self._slots if len(slot.queue) == depth]:
                task = self._next(pending)
                if task is None:
                    return
                slot = next((s for s in slots if task.spec.label in s.planners), None) or min(slots, key=lambda s: len(s.planners))
                slot.planners.add(task.spec.label)
                ref = slot.actor.run.remote(task)
                slot.queue.append(ref)
                self._running[ref] = (slot, task)

    def _collect(self, ref: object) -> tuple[Task, TaskResult]:
        """The task's result; a lost actor gives CRASHED to the task it was running."""
        ray = self._ray
        slot, task = self._running[ref]
        try:
            result = ray.get(ref)
        except ray.exceptions.RayTaskError as error:  # the actor's code raised (e.g. a task it could not unpickle)
            result = TaskResult(ERROR, message=f"the Ray worker failed: {str(error).splitlines()[0]}", detail=str(error))
        except ray.exceptions.RayError as error:  # the actor's process or node is gone
            return self._lost(slot, error)
        del self._running[ref]
        slot.queue.remove(ref)
        return task, result

    def _lost(self, slot: _Slot, error: Exception) -> tuple[Task, TaskResult]:
        """The actor's first task crashed with it; the tasks queued behind it go to other actors; a new actor takes the slot."""
        running, *queued = (self._running.pop(ref)[1] for ref in slot.queue)
        self._again[:0] = queued
        self._ray.kill(slot.actor, no_restart=True)
        slot.actor, slot.planners, slot.queue = self._actor_class.remote(self.threads), set(), []
        return running, TaskResult(CRASHED, message=_died(error), detail=str(error))

    def _disconnect(self) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False

    def close(self) -> None:
        """Kill every actor now (their worker processes die with them); a task still running is abandoned."""
        for slot in self._slots:
            self._ray.kill(slot.actor, no_restart=True)
        self._slots, self._running, self._again = [], {}, []
        self._disconnect()

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
