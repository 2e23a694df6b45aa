"""Installed versions, as datasets, trained weights, results and ``--version`` record them.

One lookup for every layer that records a version, so that each artefact names the software
that made it the same way.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

#: What is recorded for roverbench when it runs from a source tree that was never installed.
NOT_INSTALLED = "unknown (not installed)"


def package_version(package: str) -> str | None:
    """The installed version of the distribution ``package``, or None when it is not installed."""
    try:
        return version(package)
    except PackageNotFoundError:
        return None


def roverbench_version() -> str:
    """roverbench's installed version, or :data:`NOT_INSTALLED`."""
    return package_version("roverbench") or NOT_INSTALLED
