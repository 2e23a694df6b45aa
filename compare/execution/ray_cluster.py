"""Connecting this process to Ray: join a running cluster, or start a local instance for the run.

Ray is an optional extra, so nothing here imports it at module level; a
missing installation, an address that cannot be reached or a cluster too
small for the requested workers is a :class:`ClusterError`, which the
command line prints on one line.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from collections.abc import Iterator
from types import ModuleType

INSTALL_HINT = "pip install 'roverbench[ray]' (in a clone: pip install '.[ray]')"
#: Seconds to wait for a TCP connection to a cluster's address before calling it unreachable.
CONNECT_TIMEOUT_S = 5.0


class ClusterError(ValueError):
    """Ray cannot be used as asked (not installed, unreachable, too small); one line for the user."""


def import_ray() -> ModuleType:
    """The ``ray`` module, or a ClusterError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ClusterError(f"--executor ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def _check_reachable(address: str, named: str) -> None:
    """Fail fast on a host:port nobody answers on (Ray itself retries for about 20 s, logging every second)."""
    host, sep, port = address.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")  # an IPv6 address, [::1]:6379
    if not sep or not host or not port.isdigit():
        raise ClusterError(f"{named}: expected auto, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as error:
        raise ClusterError(f"{named}: cannot reach a Ray cluster there ({error})") from None


def connect(address: str | None, cpus: int | None) -> bool:
    """Connect to Ray unless already connected; returns True when this call started a local instance or joined one.

    ``address`` None starts a local instance with ``cpus`` CPUs, unless the
    ``RAY_ADDRESS`` environment variable names a cluster (as Ray documents),
    which is then joined like an ``address``: ``"auto"`` joins the cluster
    running on this machine; ``HOST:PORT`` or ``ray://HOST:PORT`` joins that
    one.  A process already connected (a test session, a reproduction
    connecting once for all its steps) keeps its connection.
    """
    ray = import_ray()
    if ray.is_initialized():
        return False
    joining = cluster_address(address)
    if joining is None:
        named, options = "starting a local Ray instance", {"address": "local", "num_cpus": cpus, "include_dashboard": False}
    else:  # a cluster joined brings its own CPUs (Ray refuses num_cpus then)
        named, options = (f"--ray-address {joining}" if address is not None else f"RAY_ADDRESS={joining}"), {"address": joining}
        if joining != "auto" and not joining.startswith("ray://"):
            _check_reachable(joining, named)
    try:
        ray.init(**options, logging_level=logging.WARNING)
    except (ConnectionError, ValueError) as error:  # ValueError: ray:// without the ray[client] extra, a bad address
        raise ClusterError(f"{named}: {str(error).splitlines()[0]}") from None
    return True


def cluster_address(address: str | None) -> str | None:
    """The cluster a run joins: ``address``, else the one ``RAY_ADDRESS`` names; None for a local instance of its own."""
    if address is not None:
        return address
    from_environment = os.environ.get("RAY_ADDRESS", "")
    return from_environment if from_environment not in ("", "local") else None


def cluster_cpus() -> int:
    """CPUs of the connected cluster, all nodes together."""
    return int(import_ray().cluster_resources().get("CPU", 0))


def check_cpus(workers: int, threads: int = 1) -> None:
    """Refuse more workers than the cluster has CPUs for (each holds ``threads``; the rest would wait forever)."""
    cpus = cluster_cpus()
    if workers * threads > cpus:
        need = f"--workers {workers}" + (f" x --threads {threads}" if threads > 1 else "")
        raise ClusterError(f"{need}: the Ray cluster has {cpus} CPUs")


@contextlib.contextmanager
def session(address: str | None, cpus: int | None) -> Iterator[None]:
    """Connected to Ray for the duration; a local instance started here is shut down at the end."""
    started = connect(address, cpus)
    try:
        yield
    finally:
        if started:
            import_ray().shutdown()
