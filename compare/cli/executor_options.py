"""``--executor`` and ``--ray-address``: where ``compare run``, ``compare dataset build`` and ``compare reproduce paper`` run their work.

Kept apart from the executors so that loading the command line imports
neither the harness nor Ray.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar

import click

if TYPE_CHECKING:
    from compare.execution.executor import Executor

EXECUTORS = ("local", "ray")
F = TypeVar("F", bound=Callable)


def executor_options(command: F) -> F:
    """Add ``--executor`` and ``--ray-address`` to a click command (in that order)."""
    command = click.option("--ray-address", default=None, metavar="ADDR",
                           help="With --executor ray: auto (the cluster running on this machine) or HOST:PORT of a cluster's head "
                                "node; without it a local Ray instance with --workers CPUs is started (docs/scaling.md).")(command)  # fmt: skip
    return click.option("--executor", type=click.Choice(EXECUTORS), default="local", show_default=True,
                        help="Where the work runs: worker processes on this machine, or a Ray cluster "
                             "(pip install 'roverbench[ray]').")(command)  # fmt: skip


def check_executor(kind: str, ray_address: str | None) -> None:
    """An address without the Ray executor is a mistake, not something to ignore."""
    from compare.execution.ray_cluster import ClusterError

    if ray_address is not None and kind != "ray":
        raise ClusterError("--ray-address needs --executor ray")


def open_executor(kind: str, workers: int | None, ray_address: str | None) -> Executor:
    """The executor of a harness run; ``workers`` None is half the CPUs here, or every CPU of a cluster joined by address."""
    from compare.execution.runner import default_harness_workers

    check_executor(kind, ray_address)
    if kind == "ray":
        from compare.execution.ray_executor import RayExecutor

        return RayExecutor(workers or (None if ray_address else default_harness_workers()), ray_address)
    from compare.execution.executor import LocalProcessExecutor

    return LocalProcessExecutor(workers or default_harness_workers())
