import logging
import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS))


@pytest.fixture(scope="session")
def ray_cluster() -> str:
    """One local Ray instance with 2 CPUs for every Ray test (starting one costs seconds); yields its address.

    Ray's processes start with this folder on PYTHONPATH, so its workers import
    ``harness_planners`` by path as local workers do.
    """
    import ray

    saved = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(TESTS), saved) if p)
    try:
        ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
    finally:
        if saved is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = saved
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


@pytest.fixture
def private_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """Planners a test registers must not outlive it: the registry's extra entries are restored afterwards."""
    from planners import registry

    monkeypatch.setattr(registry, "_extra", dict(registry._extra))
