"""Executors run tasks and report every one of them, whatever happens to the planner.

:class:`Executor` is the interface the runner uses: ``run(tasks)`` yields
``(task, result)`` pairs as tasks finish, in any order.  The distributed
backend, :class:`compare.execution.ray_executor.RayExecutor`, implements the same
method; metrics and storage never see how a task ran.

:class:`LocalProcessExecutor` runs at most ``workers`` tasks at once, one
per worker process.  A worker serves one planner configuration only, so a
planner's memory peak, caches and threads never mix with another's (a
planner that loads torch does not inflate the next one's RSS); each
configuration gets its own workers as its tasks come up.  A planner that
raises gives an ERROR result; a worker that dies gives CRASHED with its exit
code or signal; a task with no answer by its time limit gets TIME_LIMIT and
its worker (with the worker's process group) is killed and replaced.
Workers are forked from a fork server that has imported the planners once,
so starting or replacing one takes milliseconds.  Every worker dies with its
fork server (a planner may kill its worker's parent, or the OOM killer may
pick it): the tasks that were running then are run again, one at a time, so
that the innocent ones finish and only a task that takes the fork server
down while it runs alone is recorded as CRASHED.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
import types
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Protocol

from compare.execution.tasks import CRASHED, TIME_LIMIT, Task, TaskResult
from compare.execution.worker import SAFE_PATH_MARKER, serve


class Executor(Protocol):
    """Runs tasks; yields a result for every task it takes from ``tasks``."""

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, TaskResult]]: ...

    def close(self) -> None: ...


def _context() -> multiprocessing.context.BaseContext:
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["compare.execution.worker"])
        return context
    return multiprocessing.get_context("spawn")


def _start_fork_server(server: object) -> None:
    """Start (or restart) the fork server without the working directory on its path and deaf to Ctrl-C.

    Python 3.11's fork server is a ``python -c`` that does not take the
    parent's ``sys.path``, so the working directory came first on its path: a
    ``planners.py`` or a ``compare/`` there replaced the installed package in
    every worker, whose tasks all crashed. ``PYTHONSAFEPATH`` keeps it off
    (the worker module drops the variable again, so a planner's own
    subprocesses never see it). And a Ctrl-C while the server imports the
    planners printed its traceback: started with SIGINT ignored, Python
    installs no KeyboardInterrupt handler there, and the main process reports
    the interruption alone.
    """
    if _running(server):
        return  # the common case (every poll asks): touch neither the environment nor the signal handlers
    added = "PYTHONSAFEPATH" not in os.environ
    if added:
        os.environ.update({"PYTHONSAFEPATH": "1", SAFE_PATH_MARKER: "1"})
    # Only the main thread may set handlers, and one installed from C (None) could not be put back.
    previous = signal.getsignal(signal.SIGINT) if threading.current_thread() is threading.main_thread() else None
    if previous is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        server.ensure_running()
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        if added:
            os.environ.pop("PYTHONSAFEPATH", None)
            os.environ.pop(SAFE_PATH_MARKER, None)


def _running(server: object) -> bool:
    """Whether the fork server is alive, asked without reaping it (``ensure_running`` still sees it die)."""
    pid = getattr(server, "_forkserver_pid", None)
    if pid is None:
        return False
    try:
        return os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is None
    except ChildProcessError:  # not our child (this process was forked from the one that started it)
        return False


@dataclass(eq=False)
class _Worker:
    process: multiprocessing.process.BaseProcess
    connection: Connection
    planner: str  # the one planner configuration (label) this worker serves
    server: int | None  # pid of the fork server that forked it (None without one)
    task: Task | None = None
    deadline: float = 0.0
    alone: bool = False  # its task runs with no other, after a fork server died under it


@contextlib.contextmanager
def _main_module_hidden() -> Iterator[None]:
    """Start workers as if the program had no main module file.

    multiprocessing re-imports the caller's main script in every child
    (``__mp_main__``), which runs an unguarded script's top level again and
    fails outright when the program came from stdin.  Workers need nothing
    from it -- they import ``compare.execution.worker`` -- so it is hidden while one starts.
    """
    main = sys.modules["__main__"]
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = main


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


def _fork_server(context: multiprocessing.context.BaseContext) -> int | None:
    """The pid of the running fork server (started again if it died), or None for a context without one."""
    if context.get_start_method() != "forkserver":
        return None
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)  # the process's ForkServer; there is no public handle on its pid
    if server is None:
        return None
    _start_fork_server(server)
    return getattr(server, "_forkserver_pid", None)


#: What _collect returns for a task to run again (its worker died with the fork server).
_AGAIN = object()

_SERVER_DIED = (
    "the fork server that starts the workers died while this task ran alone (its planner killed its worker's "
    "parent process, or the system's OOM killer did); the worker died with it"
)


class _Lookahead:
    """An iterator whose next item can be built early, while the caller would otherwise wait."""

    def __init__(self, items: Iterator[Task]) -> None:
        self.items = items
        self.ready: Task | None = None

    def peek(self) -> Task | None:
        if self.ready is None:
            self.ready = next(self.items, None)
        return self.ready

    def take(self) -> Task:
        task, self.ready = self.ready, None
        return task


class LocalProcessExecutor:
    """At most ``workers`` tasks at once, each in a worker process of its planner, with time limits."""

    def __init__(self, workers: int, threads: int = 1) -> None:
        if workers < 1 or threads < 1:
            raise ValueError(f"workers and threads must be >= 1; got {workers} and {threads}")
        self.workers = workers
        #: Threads each worker's planner may use: the same budget for every planner (1 unless asked).
        self.threads = threads
        self._context = _context()
        self._pool: list[_Worker] = []
        self._again: deque[Task] = deque()  # tasks whose worker died with the fork server, to run alone

    def _start(self, planner: str) -> _Worker:
        parent, child = self._context.Pipe()
        process = self._context.Process(target=serve, args=(child, self.threads), name="roverbench-worker")
        server = _fork_server(self._context)  # started here, as process.start() would start it, but shielded
        with _main_module_hidden():
            try:
                process.start()
            except (EOFError, ConnectionError):  # the fork server died just now: start it again, once
                time.sleep(0.1)
                server = _fork_server(self._context)
                process.start()
        child.close()
        worker = _Worker(process, parent, planner, server)
        self._pool.append(worker)
        return worker

    def _kill(self, worker: _Worker) -> None:
        pid = worker.process.pid
        with contextlib.suppress(ProcessLookupError, PermissionError):
            if pid is not None and os.getpgid(pid) == pid:  # the worker leads its own group
                os.killpg(pid, signal.SIGKILL)
            else:
                worker.process.kill()
        worker.process.join()
        worker.connection.close()

    def _retire(self, worker: _Worker) -> None:
        """Kill a worker and forget it; its planner gets a fresh one when it next needs one."""
        self._kill(worker)
        self._pool.remove(worker)

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, TaskResult]]:
        pending = _Lookahead(iter(tasks))
        while True:
            self._fill(pending)
            busy = [w for w in self._pool if w.task is not None]
            if not busy:
                return
            pending.peek()  # build the next task (a new map, its queries) while the workers plan
            timeout = max(0.0, min(w.deadline for w in busy) - time.monotonic())
            wait([w.connection for w in busy] + [w.process.sentinel for w in busy], timeout)
            finished = []
            for worker in busy:
                task = worker.task
                outcome = self._collect(worker)
                if outcome is _AGAIN:
                    self._again.append(task)
                elif outcome is not None:
                    finished.append((task, outcome))
                    worker.task = None
            self._fill(pending)  # workers start their next task while the caller handles these results
            yield from finished

    def _fill(self, pending: _Lookahead) -> None:
        """Start tasks, in order, while fewer than ``workers`` run; a task to run again waits until it can run alone."""
        while True:
            running = [w for w in self._pool if w.task is not None]
            if any(w.alone for w in running):
                return
            if self._again:
                if not running:
                    self._dispatch(self._again.popleft(), alone=True)
                return
            if len(running) >= self.workers or pending.peek() is None:
                return
            self._dispatch(pending.take())

    def _dispatch(self, task: Task, alone: bool = False) -> None:
        """Send a task to an idle worker of its planner (a new one if there is none or it died)."""
        label = task.spec.label
        worker = next((w for w in self._pool if w.planner == label and w.task is None), None)
        if worker is not None and not worker.process.is_alive():
            self._retire(worker)
            worker = None
        worker = worker or self._start(label)
        try:
            worker.connection.send(task)
        except (BrokenPipeError, OSError):
            self._retire(worker)
            worker = self._start(label)
            worker.connection.send(task)
        worker.task, worker.deadline, worker.alone = task, time.monotonic() + task.time_limit, alone

    def _collect(self, worker: _Worker) -> TaskResult | object | None:
        """The worker's result if it has one, a failure if it died or ran out of time, _AGAIN to run it again, else None."""
        if worker.connection.poll():
            try:
                return worker.connection.recv()
            except (EOFError, OSError):
                pass  # the pipe closed: the worker died
            worker.process.join(timeout=1.0)
            return self._died(worker)
        if not worker.process.is_alive():
            return self._died(worker)
        if time.monotonic() >= worker.deadline:
            limit = worker.task.time_limit if worker.task is not None else 0.0
            result = TaskResult(
                TIME_LIMIT,
                message=f"no answer within the task time limit of {limit:g} s; the worker was killed",
                worker_pid=worker.process.pid or 0,
                worker_seconds=limit,
            )
            self._retire(worker)
            return result
        return None

    def _server_died(self, worker: _Worker) -> bool:
        """Whether the fork server that forked this dead worker died too.

        multiprocessing reports a worker as exit code 255 when it loses its
        fork server; the server may still be exiting then, so that case waits
        up to a second for it to be gone.
        """
        if worker.server is None:
            return False
        deadline = time.monotonic() + (1.0 if worker.process.exitcode == 255 else 0.0)
        while _fork_server(self._context) == worker.server:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
        return True

    def _died(self, worker: _Worker) -> TaskResult | object:
        """A dead worker's task: CRASHED, or _AGAIN when its fork server died too (unless it already ran alone)."""
        server_died = self._server_died(worker)
        pid = worker.process.pid or 0
        self._retire(worker)
        if not server_died:
            return TaskResult(CRASHED, message=_exit_reason(worker.process.exitcode), worker_pid=pid)
        return TaskResult(CRASHED, message=_SERVER_DIED, worker_pid=pid) if worker.alone else _AGAIN

    def close(self) -> None:
        """Stop every worker now; a task still running is abandoned (it was never recorded)."""
        for worker in self._pool:
            if worker.task is None:
                with contextlib.suppress(OSError):
                    worker.connection.send(None)  # idle: ask it to exit
        deadline = time.monotonic() + 2.0
        for worker in self._pool:
            if worker.task is None:
                worker.process.join(timeout=max(0.0, deadline - time.monotonic()))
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
