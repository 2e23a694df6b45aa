"""What every layer that runs work in child processes shares: how many CPUs there are, and dying with the parent.

The OMPL fork server (:mod:`planners.ompl.server`), the harness's workers
(:mod:`compare.execution.worker`) and the dataset builds
(:mod:`learned.datasets`) all start children; this is the lowest layer they
can all import.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

#: prctl option: the signal the kernel sends this process when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1
#: Seconds between checks of the parent where prctl is missing.
_WATCH_INTERVAL_S = 1.0


def usable_cpus() -> int:
    """The CPUs this process may run on: its affinity mask where the OS has one (Linux), else every CPU."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def die_with_parent() -> None:
    """End this process when the one that started it dies, even while it is busy.

    A child that outlived a killed parent would hold CPUs, GPU memory and
    open files with no one left to read its results.  On Linux the kernel
    kills it (PR_SET_PDEATHSIG, SIGKILL), and a parent that died just before
    this call ends it at once; elsewhere a daemon thread polls the parent's pid.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_WATCH_INTERVAL_S)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="roverbench-parent-watch").start()
