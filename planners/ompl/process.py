"""OMPL runs in fresh worker processes; this module starts them and talks to them.

Why processes: OMPL's random generator can be seeded only once per process,
before any planner exists (``ompl.util.RNG.setSeed``), so a reproducible
solve needs a process in which OMPL has never drawn a random number; and
OMPL's ``solve`` holds the Python lock, so parallel solves need processes
anyway.

How: a *fork server* — a plain ``python`` subprocess that imports OMPL and
loads our compiled kernels but never plans — forks one worker per session
(one rover's solve, or one PRM* roadmap and its queries).  Each worker starts
pristine within milliseconds, seeds OMPL, answers its jobs and exits.  The
server is started with ``subprocess`` rather than ``multiprocessing``, so it
needs no ``if __name__ == "__main__"`` guard in the caller's script and works
inside daemonic pool workers.  It exits when its parent closes the pipe or
dies, and a worker dies with its server.

This module is the parent side; the code that runs in the OMPL processes is
:mod:`planners.ompl.server` and :mod:`planners.ompl.worker`, and the messages
between them are :mod:`planners.ompl.protocol`.  Only :func:`ompl_problem`
imports ``ompl`` here, to say whether it can be used.  Needs ``os.fork``
(Linux, macOS).
"""

from __future__ import annotations

import atexit
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing.connection import Connection, wait
from typing import Any

from .protocol import OPEN, PING, Job, Reply

_SERVER_CODE = (
    "import json, sys; sys.path[:] = json.loads(sys.argv[1]); from planners.ompl.server import serve_forever; serve_forever()"
)


class OMPLUnavailable(RuntimeError):
    """OMPL cannot be imported or used here; the message says why."""


def ompl_problem() -> str:
    """Why OMPL's Python bindings are unusable here, or '' when they import fine."""
    try:
        from ompl import base, geometric, util  # noqa: F401
    except Exception as error:  # an ImportError, or a broken binary
        return f"OMPL is not installed/usable: {type(error).__name__}: {error}"
    if not hasattr(os, "fork"):
        return "OMPL is not installed/usable: the OMPL planners need os.fork (Linux or macOS)"
    return ""


class _Server:
    """One fork-server subprocess and the two ends of its pipes."""

    def __init__(self) -> None:
        paths = [os.path.abspath(p) if p else os.getcwd() for p in sys.path]
        self.process = subprocess.Popen(
            [sys.executable, "-c", _SERVER_CODE, json.dumps(paths)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            process_group=0,  # its own group, so that kill() also ends the worker it forked
        )
        self.outbox = Connection(os.dup(self.process.stdin.fileno()), readable=False)
        self.inbox = Connection(os.dup(self.process.stdout.fileno()), writable=False)
        self.process.stdin.close()
        self.process.stdout.close()

    def kill(self) -> None:
        """End the server and any worker it forked (they share its process group)."""
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.close()

    def close(self) -> None:
        self.outbox.close()
        self.inbox.close()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


_idle: list[_Server] = []
_lock = threading.Lock()


def _acquire() -> _Server:
    with _lock:
        while _idle:
            server = _idle.pop()
            if server.process.poll() is None:
                return server
            server.close()
    return _Server()


def _release(server: _Server, healthy: bool) -> None:
    if healthy and server.process.poll() is None:
        with _lock:
            _idle.append(server)
    else:
        server.kill()


@atexit.register
def shutdown() -> None:
    """Stop the idle fork servers (they also stop by themselves when this process exits)."""
    with _lock:
        servers = list(_idle)
        _idle.clear()
    for server in servers:
        server.close()


def _receive(server: _Server) -> Any:
    try:
        return server.inbox.recv()
    except EOFError:
        raise RuntimeError(f"the OMPL fork server exited (code {server.process.poll()})") from None


class Session:
    """One fresh worker, forked for a run of jobs that share OMPL's random stream.

    End it with ``finish`` (the server goes back to the pool) or ``abandon``
    (after a failure: the server and its worker are killed, so no reply is
    left half-read in the pipe).
    """

    def __init__(self, server: _Server) -> None:
        self.server = server
        server.outbox.send(OPEN)
        self._check(_receive(server))
        self.opened = time.monotonic()

    @staticmethod
    def _check(reply: Any) -> Any:
        if isinstance(reply, Reply) and reply.outcome == "error":
            raise (OMPLUnavailable if "not installed/usable" in reply.error else RuntimeError)(reply.error)
        return reply

    def submit(self, job: Job) -> None:
        deadline = None if job.seconds is None else self.opened + job.seconds
        self.server.outbox.send(dataclasses.replace(job, deadline=deadline))

    def result(self) -> Reply:
        return self._check(_receive(self.server))

    def run(self, job: Job) -> Reply:
        self.submit(job)
        return self.result()

    def finish(self) -> None:
        self.server.outbox.send(None)
        _release(self.server, healthy=True)

    def abandon(self) -> None:
        _release(self.server, healthy=False)


def prepare() -> None:
    """Start a fork server now, if none is idle, and wait until it has OMPL loaded."""
    server = _acquire()
    healthy = False
    try:
        server.outbox.send(PING)
        Session._check(_receive(server))
        healthy = True
    finally:
        _release(server, healthy)


def open_session() -> Session:
    """A fresh worker on an idle (or new) fork server."""
    server = _acquire()
    try:
        return Session(server)
    except BaseException:
        _release(server, healthy=False)
        raise


@contextmanager
def session() -> Iterator[Session]:
    """A fresh worker for the block, finished after it or abandoned if it raises."""
    opened = open_session()
    try:
        yield opened
    except BaseException:
        opened.abandon()
        raise
    opened.finish()


def run_jobs(jobs: list[Job], parallel: int = 1) -> list[Reply]:
    """Each job in its own fresh worker, at most ``parallel`` at a time; replies in job order."""
    replies: list[Reply | None] = [None] * len(jobs)
    queue = list(enumerate(jobs))[::-1]
    active: dict[Connection, tuple[int, Session]] = {}
    try:
        while queue or active:
            while queue and len(active) < parallel:
                index, job = queue.pop()
                opened = open_session()
                active[opened.server.inbox] = (index, opened)
                opened.submit(job)
            for connection in wait(list(active)):
                index, opened = active[connection]
                replies[index] = opened.result()
                del active[connection]
                opened.finish()
    finally:
        for _, opened in active.values():
            opened.abandon()
    return replies  # type: ignore[return-value]
