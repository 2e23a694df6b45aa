"""The budget contract: planners honour the Budget or declare ``ignores_budget``; the harness checks which.

Covers the CLI (``--budget-count`` reaching the planner and the experiment
key, bad OMPL parameters refused before any work), the report's overrun flag
for a planner that breaks its time budget, and ``check_budget`` catching
planners whose behaviour breaks what their tags promise.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from cli_checks import fails_with_one_line
from click.testing import CliRunner

import planners
from compare.cli.main import cli
from planners import Budget
from planners.astar import AStarPlanner
from planners.checks import BUDGET_CHECK_COUNT, check_budget, planner_checks
from planners.dijkstra import DijkstraPlanner

pytestmark = pytest.mark.usefixtures("private_registry")

SUITE = ("--suite", "grid16-v1", "--maps", "1", "--rovers", "2", "--workers", "1")


def _run(*args: str) -> None:
    result = CliRunner().invoke(cli, ["run", *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output


def _stored_runs(out: Path) -> list[tuple[str, str, int]]:
    with sqlite3.connect(out / "results.sqlite") as db:
        return db.execute(
            "SELECT p.label, x.status, x.expansions FROM results x JOIN runs r ON r.id = x.run_id"
            " JOIN planners p ON p.id = r.planner_id ORDER BY p.position, r.map_index, r.goal_index, x.rover_index"
        ).fetchall()


# -- bad planner parameters: refused before any work -------------------------------------


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("rrtstar:range=-1", "range must be a finite number > 0; got -1"),
        ("rrtstar:range=0", "range must be a finite number > 0; got 0"),
        ("rrtstar:range=nan", "range must be a finite number > 0; got 'nan'"),
        ("rrtstar:range=abc", "range must be a finite number > 0; got 'abc'"),
        ("rrtstar:goal_bias=5", "goal_bias must be a finite number in [0, 1]; got 5"),
        ("fmt:iterations=0", "iterations must be a positive integer or None; got 0"),
    ],
)
def test_bad_ompl_parameters_exit_2_before_any_work(spec: str, expected: str, tmp_path: Path) -> None:
    fails_with_one_line(["run", "--planners", spec, "--maps", "1", "--rovers", "1", "--out", str(tmp_path / "x")], expected)
    assert not (tmp_path / "x").exists()


# -- --budget-count -----------------------------------------------------------------------


def test_budget_count_reaches_the_planner_and_the_experiment_key(tmp_path: Path) -> None:
    counted, free = tmp_path / "counted", tmp_path / "free"
    _run("--planners", "astar", *SUITE, "--budget-count", "1", "--out", str(counted))
    _run("--planners", "astar", *SUITE, "--out", str(free))
    limited, unlimited = _stored_runs(counted), _stored_runs(free)
    assert {status for _, status, _ in limited} == {"timeout"}, "one expansion cannot reach a goal on a 16x16 map"
    assert all(expansions <= 1 for *_, expansions in limited)
    assert {status for _, status, _ in unlimited} == {"solved"}
    with sqlite3.connect(counted / "results.sqlite") as db:
        command, budget_s = db.execute("SELECT command, budget_s FROM experiment").fetchone()
    assert "--budget-count 1" in command and "--budget " not in command and budget_s is None  # a count alone
    fails_with_one_line(
        ["run", "--planners", "astar", *SUITE, "--budget-count", "2", "--out", str(counted)], "budget_count 1 there, 2 now"
    )
    fails_with_one_line(["run", "--budget-count", "0", "--out", str(tmp_path / "never")], "'--budget-count'")


def test_budget_count_with_an_explicit_time_budget_keeps_both(tmp_path: Path) -> None:
    out = tmp_path / "both"
    _run("--planners", "astar", *SUITE, "--budget", "2", "--budget-count", "1", "--out", str(out))
    with sqlite3.connect(out / "results.sqlite") as db:
        command, budget_s = db.execute("SELECT command, budget_s FROM experiment").fetchone()
    assert budget_s == 2.0 and "--budget 2 --budget-count 1" in command
    assert {status for _, status, _ in _stored_runs(out)} == {"timeout"}


# -- the report flags overruns ------------------------------------------------------------


def test_report_flags_the_overrun_of_a_planner_that_promises_the_budget(tmp_path: Path) -> None:
    planners.register("overrun", "budget_planners:OverrunPlanner")
    planners.register("declared_overrun", "budget_planners:DeclaredOverrunPlanner")
    out = tmp_path / "run"
    _run("--planners", "dijkstra,overrun:delay=0.3,declared_overrun:delay=0.3", *SUITE, "--budget", "0.05", "--out", str(out))
    result = CliRunner().invoke(cli, ["report", str(out)])
    assert result.exit_code == 0, result.output
    report = (out / "report.md").read_text()
    rows = {line.split(" | ")[0].strip("| "): line for line in report.splitlines() if line.startswith("| ") and " of 2 |" in line}
    assert rows["dijkstra"].endswith("| 0 of 2 | yes |")
    assert rows["overrun:delay=0.3"].endswith("| 2 of 2 | **no: 2 task(s) over budget** |")
    assert rows["declared_overrun:delay=0.3"].endswith("| 2 of 2 | no: tagged ignores_budget |")
    assert "ignores_budget" in report.split("## Planners")[1]  # the tag is listed with the planner


def test_compare_list_shows_which_planners_ignore_the_budget() -> None:
    planners.register("declared_overrun", "budget_planners:DeclaredOverrunPlanner")
    listing = CliRunner().invoke(cli, ["list"], terminal_width=400, env={"COLUMNS": "400"})
    assert listing.exit_code == 0, listing.output
    rows = {line.split("│")[1].strip(): line for line in listing.output.splitlines() if line.count("│") > 3}
    assert "ignores_budget" in rows["declared_overrun"] and "ignores_budget" in rows["dbcnn"]
    assert "ignores_budget" not in rows["astar"] and "ignores_budget" not in rows["rrtstar"]


# -- check_budget ---------------------------------------------------------------------------


class _Overspender(DijkstraPlanner):
    """Reports more expansions than a count budget allows (it ignores the count)."""

    def solve_batch(self, state, starts, budget, seeds):
        batch = super().solve_batch(state, starts, Budget(), seeds)
        return type(batch).build(batch.starts, batch.codes, batch.costs, batch.offsets, batch.points,
                                 np.full(len(batch), 10 * BUDGET_CHECK_COUNT), batch.samples, batch.messages)  # fmt: skip

    def setup(self, terrain, goal, budget, seed):
        return super().setup(terrain, goal, Budget(), seed)  # no count for the shared search either


class _Restless(AStarPlanner):
    """Within the count, but different answers for the same seed and count: the count does not make it reproducible."""

    def __init__(self) -> None:
        self._calls = 0

    def solve_batch(self, state, starts, budget, seeds):
        self._calls += 1
        batch = super().solve_batch(state, starts, budget, seeds)
        return type(batch).build(batch.starts, batch.codes, batch.costs, batch.offsets, batch.points,
                                 np.full(len(batch), self._calls), batch.samples, batch.messages)  # fmt: skip


def test_check_budget_catches_a_planner_that_overruns_its_time_budget() -> None:
    from budget_planners import OverrunPlanner

    with pytest.raises(AssertionError, match=r"took \d+\.\d\d s, over the 0\.30 s the budget gives"):
        check_budget(OverrunPlanner(delay=2.0))


@pytest.mark.parametrize(
    ("planner", "message"),
    [(_Overspender(), r"reported 300 expansions under Budget\(expansions=30\)"), (_Restless(), "two calls with seed 3")],
)
def test_check_budget_catches_a_planner_that_ignores_the_count(planner, message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_budget(planner)


def test_check_budget_applies_unless_the_planner_declares_ignores_budget() -> None:
    from budget_planners import DeclaredOverrunPlanner

    assert "check_budget" in [check.name for check in planner_checks(DijkstraPlanner())]
    assert "check_budget" not in [check.name for check in planner_checks(DeclaredOverrunPlanner())]
    assert "check_budget" not in [check.name for check in planner_checks(planners.make("dbcnn"))]
    check_budget(DijkstraPlanner())  # an honest planner passes
