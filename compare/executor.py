"""Executors run tasks and report every one of them, whatever happens to the planner.

:class:`Executor` is the interface the runner uses: ``run(tasks)`` yields
``(task, result)`` pairs as tasks finish, in any order.  A distributed
backend implements the same method; metrics and storage never see how a
task ran.

:class:`LocalProcessExecutor` keeps a few worker processes, one task each
at a time.  A planner that raises gives an ERROR result; a worker that dies
gives CRASHED with its exit code or signal; a task with no answer by its time
limit gets TIME_LIMIT and its worker (with the worker's process group) is
killed and replaced.  Workers are forked from a fork server that has
imported the planners once, so starting or replacing one takes milliseconds.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Protocol

from .tasks import CRASHED, TIME_LIMIT, Task, TaskResult
from .worker import serve


class Executor(Protocol):
    """Runs tasks; yields a result for every task it takes from ``tasks``."""

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, TaskResult]]:
        pending = iter(tasks)
        if not self._pool:
            self._pool = [self._start() for _ in range(self.workers)]
        while True:
            self._fill(pending)
            busy = [w for w in self._pool if w.task is not None]
            if not busy:
                return
            timeout = max(0.0, min(w.deadline for w in busy) - time.monotonic())
            wait([w.connection for w in busy] + [w.process.sentinel for w in busy], timeout)
            finished = []
            for worker in busy:
                outcome = self._collect(worker)
                if outcome is not None:
                    finished.append((worker.task, outcome))
                    worker.task = None
            self._fill(pending)  # workers start their next task while the caller handles these results
            yield from finished

    def _fill(self, pending: Iterator[Task]) -> None:
        """Give every idle worker the next task, while there are tasks."""
        for index in range(len(self._pool)):
            if self._pool[index].task is None:
                task = next(pending, None)
                if task is None:
                    return
                self._dispatch(index, task)

    def _dispatch(self, index: int, task: Task) -> None:
        """Send a task to an idle worker, replacing the worker first if it has died."""
        worker = self._pool[index]
        if not worker.process.is_alive():
            self._replace(worker)
            worker = self._pool[index]
        try:
            worker.connection.send(task)
        except (BrokenPipeError, OSError):
            self._replace(worker)
            worker = self._pool[index]
            worker.connection.send(task)
        worker.task, worker.deadline = task, time.monotonic() + task.time_limit

    def _collect(self, worker: _Worker) -> TaskResult | None:
        """The worker's result if it has one, a failure if it died or ran out of time, else None."""
        if worker.connection.poll():
            try:
                return worker.connection.recv()
            except (EOFError, OSError):
                pass  # the pipe closed: the worker died
            worker.process.join(timeout=1.0)
            result = TaskResult(CRASHED, message=_exit_reason(worker.process.exitcode), worker_pid=worker.process.pid or 0)
            self._replace(worker)
            return result
        if not worker.process.is_alive():
            result = TaskResult(CRASHED, message=_exit_reason(worker.process.exitcode), worker_pid=worker.process.pid or 0)
            self._replace(worker)
            return result
        if time.monotonic() >= worker.deadline:
            limit = worker.task.time_limit if worker.task is not None else 0.0
            result = TaskResult(
                TIME_LIMIT,
                message=f"no answer within the task time limit of {limit:g} s; the worker was killed",
                worker_pid=worker.process.pid or 0,
                worker_seconds=limit,
            )
            self._replace(worker)
            return result
        return None

    def close(self) -> None:
        """Stop every worker now; a task still running is abandoned (it was never recorded)."""
        for worker in self._pool:
            if worker.task is None:
                with contextlib.suppress(OSError, BrokenPipeError):
                    worker.connection.send(None)
                worker.process.join(timeout=2.0)
            if worker.process.is_alive():
                self._kill(worker)
            else:
                worker.process.join()
                worker.connection.close()
        self._pool = []

    def __enter__(self) -> LocalProcessExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
