"""``--executor`` and ``--ray-address``: where ``compare run``, ``compare dataset build`` and ``compare reproduce paper`` run their work.

The options only; choosing and opening the executor is :mod:`compare.execution.selection`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import click

from compare.execution.selection import EXECUTORS

F = TypeVar("F", bound=Callable)


def executor_options(command: F) -> F:
    """Add ``--executor`` and ``--ray-address`` to a click command (in that order)."""
    command = click.option("--ray-address", default=None, metavar="ADDR",
                           help="With --executor ray: auto (the cluster running on this machine) or HOST:PORT of a cluster's head "
                                "node; without it a local Ray instance with the CPUs --workers need is started (docs/scaling.md).")(command)  # fmt: skip
    return click.option("--executor", type=click.Choice(EXECUTORS), default="local", show_default=True,
                        help="Where the work runs: worker processes on this machine, or a Ray cluster "
                             "(pip install 'roverbench[ray]').")(command)  # fmt: skip
