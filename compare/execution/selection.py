"""Which executor runs a harness run, a dataset build or a reproduction, and opening it.

Light to import (the executors load when opened), so that the command line's
options can name the choices without importing the harness or Ray.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from compare.execution.executor import Executor

EXECUTORS = ("local", "ray")


def check_executor(kind: str, ray_address: str | None) -> None:
    """An address without the Ray executor is a mistake, not something to ignore."""
    from compare.execution.ray_cluster import ClusterError

    if ray_address is not None and kind != "ray":
        raise ClusterError("--ray-address needs --executor ray")


def open_executor(kind: str, workers: int | None, ray_address: str | None, threads: int = 1) -> Executor:
    """The executor of a harness run, ``threads`` threads per worker.

    ``workers`` None is half the CPUs here, or every CPU of a cluster joined (by ``ray_address`` or ``RAY_ADDRESS``).
    """
    from compare.execution.runner import default_harness_workers

    check_executor(kind, ray_address)
    if kind == "ray":
        from compare.execution.ray_cluster import cluster_address
        from compare.execution.ray_executor import RayExecutor

        return RayExecutor(workers or (None if cluster_address(ray_address) else default_harness_workers()), ray_address, threads)
    from compare.execution.executor import LocalProcessExecutor

    return LocalProcessExecutor(workers or default_harness_workers(), threads)
