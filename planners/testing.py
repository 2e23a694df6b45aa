"""pytest helper: one test per conformance check, as scikit-learn's ``parametrize_with_checks``.

from planners.testing import parametrize_with_checks

@parametrize_with_checks([MyPlanner(alpha=0.5)])
def test_my_planner(planner, check):
    check(planner)
"""

from __future__ import annotations

from collections.abc import Iterable

from .base import Planner
from .checks import planner_checks


def parametrize_with_checks(planners: Iterable[Planner]):
    """A ``pytest.mark.parametrize`` over (planner, check) for every applicable check."""
    import pytest

    cases, ids = [], []
    for planner in planners:
        for check in planner_checks(planner):
            cases.append((planner, check))
            ids.append(f"{planner.name or type(planner).__name__}-{check.name}")
    return pytest.mark.parametrize(("planner", "check"), cases, ids=ids)
