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

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, TaskResult]]: ...

    def close(self) -> None: ...


def _context() -> multiprocessing.context.BaseContext:
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["compare.worker"])
        return context
    return multiprocessing.get_context("spawn")


@dataclass(eq=False)
class _Worker:
    process: multiprocessing.process.BaseProcess
    connection: Connection
    task: Task | None = None
    deadline: float = 0.0


def _exit_reason(code: int | None) -> str:
    if code is None:
        return "the worker process stopped answering"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the worker process was killed by {name}"
    return f"the worker process exited with code {code}"


class LocalProcessExecutor:
    """A pool of ``workers`` local processes with per-task time limits."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1; got {workers}")
        self.workers = workers
        self._context = _context()
        self._pool: list[_Worker] = []

    def _start(self) -> _Worker:
        parent, child = self._context.Pipe()
        process = self._context.Process(target=serve, args=(child,), name="roverbench-worker")
        process.start()
        child.close()
        return _Worker(process, parent)

    def _kill(self, worker: _Worker) -> None:
        pid = worker.process.pid
        with contextlib.suppress(ProcessLookupError, PermissionError):
            if pid is not None and os.getpgid(pid) == pid:  # the worker leads its own group
                os.killpg(pid, signal.SIGKILL)
            else:
                worker.process.kill()
        worker.process.join()
        worker.connection.close()

    def _replace(self, worker: _Worker) -> None:
        self._kill(worker)
        self._pool[self._pool.index(worker)] = self._start()

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, TaskResult]]:
        pending = iter(tasks)
        exhausted = False
        if not self._pool:
            self._pool = [self._start() for _ in range(self.workers)]
        while True:
            for index in range(len(self._pool)):
                if self._pool[index].task is None and not exhausted:
                    task = next(pending, None)
                    if task is None:
                        exhausted = True
                        break
                    self._dispatch(index, task)
            busy = [w for w in self._pool if w.task is not None]
            if not busy:
                return
            timeout = max(0.0, min(w.deadline for w in busy) - time.monotonic())
            wait([w.connection for w in busy] + [w.process.sentinel for w in busy], timeout)
            for worker in busy:
                outcome = self._collect(worker)
                if outcome is not None:
                    task, worker.task = worker.task, None
                    yield task, outcome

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
