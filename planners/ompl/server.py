"""The fork server: the process that imports OMPL, then forks one fresh worker per session.

It runs in a plain ``python`` subprocess started by :mod:`planners.ompl.process`
and never plans itself, so every worker it forks starts with OMPL loaded and
OMPL's random generator untouched.  It exits when its parent closes the pipe or
dies, and a worker dies with its server (:func:`planners.child_processes.die_with_parent`).
"""

from __future__ import annotations

import os
import signal
from multiprocessing.connection import Connection

from ..child_processes import die_with_parent
from .protocol import OPEN, PING, READY, error_reply


def serve_forever() -> None:
    """Fork server main loop: one forked worker per 'open', until the parent goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; forked workers inherit this
    die_with_parent()
    inbox = Connection(os.dup(0), writable=False)
    outbox = Connection(os.dup(1), readable=False)
    os.dup2(2, 1)  # OMPL prints to stdout: keep it out of the reply stream
    os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
    try:
        from . import worker as ompl_worker
    except Exception as error:
        worker, problem = None, f"OMPL is not installed/usable: {type(error).__name__}: {error}"
    else:
        worker, problem = ompl_worker, ""
    while True:
        try:
            message = inbox.recv()
        except EOFError:
            os._exit(0)
        if message == PING and worker is not None:
            outbox.send(READY)
            continue
        if message != OPEN or worker is None:
            outbox.send(error_reply(problem or f"protocol error: expected {OPEN!r}, got {message!r}"))
            continue
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                die_with_parent()
                outbox.send(READY)
                worker.serve(inbox, outbox)
                code = 0
            finally:
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        if status != 0:
            outbox.send(error_reply(f"the OMPL worker process died ({_describe(status)})"))


def _describe(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"signal {os.WTERMSIG(status)}"
    return f"exit code {os.WEXITSTATUS(status)}"
