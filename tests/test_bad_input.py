"""The reliability catalogue, through the real command line: bad numbers, bad planner configurations, misbehaving planners.

User errors must end with exit code 2 and one line, before any directory is
made; a planner's misbehaviour must end with exit code 0 and that planner's
tasks recorded as failures that name the problem, while every other
planner's tasks finish and the experiment stays readable (report, export,
resume).  Files, directories and datasets are in test_bad_files.py.
"""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest
from cli_checks import fails_with_one_line
from click.testing import CliRunner

import planners
from compare.cli.main import cli
from learned.weights import shipped

pytestmark = pytest.mark.usefixtures("private_registry")

SMALL = ["--suite", "grid16-v1", "--maps", "1", "--rovers", "3", "--workers", "1"]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--task-timeout", "nan"], ("'--task-timeout'", "not a finite number")),
        (["--task-timeout", "inf"], ("'--task-timeout'", "0<x<=604800")),
        (["--task-timeout", "1e12"], ("'--task-timeout'", "0<x<=604800")),
        (["--budget", "nan"], ("'--budget'", "not a finite number")),
        (["--budget", "inf"], ("'--budget'", "0<x<=3600")),
        (["--budget", "1e308"], ("'--budget'", "0<x<=3600")),
        (["--seed", "99999999999999999999999"], ("'--seed'", "0<=x<=9223372036854775807")),
        (["--rovers", "1000000000"], ("--rovers 1,000,000,000 needs about", "GiB available")),
        (["--maps", "100000000"], ("400,000,000 tasks", "at most 2,000,000")),
        (["--planners", "dbcnn:weights=/missing"], ("planner 'dbcnn'", "'/missing'", "neither a shipped name")),
        (["--planners", "dbcnn:weights=vin-grid64"], ("weights of model 'vin'", "the planner is 'dbcnn'")),
        (["--planners", "dbcnn:weights=dbcnn-mars128"], ("cannot run on suite grid16-v1", "made for 2 image channel(s) at cell_px=4")),
        (["--planners", "dbcnn:max_steps=-3"], ("max_steps must be a non-negative integer",)),
        (["--planners", "dbcnn:device=tpu"], ("device 'tpu'", "expected auto, cpu")),
    ],
)
def test_bad_numbers_and_configurations_stop_before_any_work(args: list[str], expected: tuple[str, ...], tmp_path: Path) -> None:
    fails_with_one_line(["run", "--suite", "grid16-v1", *args, "--out", str(tmp_path / "never")], *expected)
    assert not (tmp_path / "never").exists()


def test_weights_whose_hash_does_not_match_are_refused_up_front(tmp_path: Path) -> None:
    original = shipped()["dbcnn-grid64"]
    tensors = tmp_path / original.tensors_path.name
    shutil.copy(original.tensors_path, tensors)
    shutil.copy(original.sidecar_path, tmp_path / original.sidecar_path.name)
    data = bytearray(tensors.read_bytes())
    data[-1] ^= 0xFF
    tensors.write_bytes(bytes(data))
    fails_with_one_line(["run", "--planners", f"dbcnn:weights={tensors}", "--out", str(tmp_path / "never")], "sha256 does not match")
    assert not (tmp_path / "never").exists()


def test_run_device_is_context_not_identity(tmp_path: Path) -> None:
    out = tmp_path / "x"
    result = CliRunner().invoke(cli, ["run", *SMALL, "--planners", "astar,dbcnn", "--device", "cpu", "--baseline", "dbcnn", "--out", str(out)])
    assert result.exit_code == 0, result.output
    with sqlite3.connect(out / "results.sqlite") as db:
        assert db.execute("SELECT label, params_json FROM planners ORDER BY position").fetchall() == [("astar", "{}"), ("dbcnn", "{}")]
        assert {device for (device,) in db.execute("SELECT DISTINCT device FROM runs WHERE planner_id = 2")} == {"cpu"}


#: misbehaving_planners class -> what the stored failure must name
MALFORMED = {
    "ReturnsNone": "plan() returned NoneType, not a planners.Plan",
    "ReturnsText": "plan() returned str",
    "NoBatch": "Plan.batch is NoneType",
    "NoneRover": "RoverBatch.costs",
    "TextExpansions": "RoverBatch.expansions",
    "TextSeconds": "Plan.setup_seconds is 'fast'",
    "NanSeconds": "Plan.planning_seconds is nan",
    "NegativeSeconds": "Plan.setup_seconds is -1.0",
    "BananaStatus": "RoverBatch.codes holds values that are not status codes",
    "NanCost": "RoverBatch.costs holds a cost of a solved rover",
    "FewerRovers": "RoverBatch.codes has shape (2,), not (3,)",
    "TextDevice": "Plan.setup_expansions is 'many'",
}


def test_malformed_plans_fail_their_own_tasks_and_poison_nothing(tmp_path: Path) -> None:
    for name in MALFORMED:
        planners.register(name.lower(), f"misbehaving_planners:{name}")
    out = tmp_path / "x"
    command = ["run", *SMALL, "--planners", ",".join(["astar", *(name.lower() for name in MALFORMED)]), "--out", str(out)]
    result = CliRunner().invoke(cli, command)
    assert result.exit_code == 0, result.output
    with sqlite3.connect(out / "results.sqlite") as db:
        runs = db.execute("SELECT p.label, r.status, r.message FROM runs r JOIN planners p ON p.id = r.planner_id").fetchall()
        typed = db.execute("SELECT COUNT(*) FROM runs WHERE typeof(setup_s) NOT IN ('real', 'null')").fetchone()[0]
    assert {status for label, status, _ in runs if label == "astar"} == {"done"}
    for name, expected in MALFORMED.items():
        stored = [(status, message) for label, status, message in runs if label == name.lower()]
        assert stored and all(status == "error" and expected in message for status, message in stored), (name, stored)
    assert typed == 0
    assert CliRunner().invoke(cli, ["report", str(out)]).exit_code == 0
    assert CliRunner().invoke(cli, ["export", str(out), "--csv", "--to", str(tmp_path / "csv")]).exit_code == 0
    again = CliRunner().invoke(cli, command)
    assert again.exit_code == 0 and "tasks already done" in again.output, again.output


def test_a_planner_that_kills_the_fork_server_fails_alone(tmp_path: Path) -> None:
    planners.register("kill_fork_server", "misbehaving_planners:KillsForkServer")
    out = tmp_path / "x"
    args = ["run", "--suite", "grid16-v1", "--maps", "2", "--rovers", "2", "--workers", "2", "--budget", "1"]
    result = CliRunner().invoke(cli, [*args, "--planners", "astar,kill_fork_server,dijkstra", "--out", str(out)])
    assert result.exit_code == 0, result.output
    with sqlite3.connect(out / "results.sqlite") as db:
        runs = db.execute("SELECT p.label, r.status, r.message FROM runs r JOIN planners p ON p.id = r.planner_id").fetchall()
    assert len(runs) == 3 * 2 * 2
    assert {status for label, status, _ in runs if label != "kill_fork_server"} == {"done"}
    culprit = [(status, message) for label, status, message in runs if label == "kill_fork_server"]
    assert all(status == "crashed" and "fork server" in message for status, message in culprit), culprit


def test_a_poisoned_store_is_reported_not_crashed_on(tmp_path: Path) -> None:
    """A results file from before the checks (a text in a number column) stops report with one line."""
    out = tmp_path / "x"
    assert CliRunner().invoke(cli, ["run", *SMALL, "--planners", "dijkstra", "--out", str(out)]).exit_code == 0
    with sqlite3.connect(out / "results.sqlite") as db:
        db.execute("PRAGMA writable_schema = ON")  # an old, non-STRICT table, as older releases made them
        db.execute("UPDATE sqlite_master SET sql = replace(sql, ') STRICT', ')') WHERE name = 'runs'")
    with sqlite3.connect(out / "results.sqlite") as db:
        db.execute("UPDATE runs SET setup_s = 'fast' WHERE id = 1")
        assert db.execute("SELECT typeof(setup_s) FROM runs WHERE id = 1").fetchone()[0] == "text"
    fails_with_one_line(["report", str(out)], "'setup_s' holds 'fast', which is not a number")


def test_a_registered_planner_that_cannot_be_loaded_is_one_line_in_run_and_listed_as_unavailable(tmp_path: Path) -> None:
    broken = {
        "missing-module": ("no_such_module_anywhere:Planner", "ModuleNotFoundError"),
        "missing-class": ("misbehaving_planners:NoSuchClass", "AttributeError"),
        "not-a-planner": ("misbehaving_planners:NotAPlanner", "not a planners.Planner subclass"),
    }
    for name, (target, _) in broken.items():
        planners.register(name, target)
    planners.register("broken-check", "misbehaving_planners:BrokenAvailabilityCheck")
    for name, (_, why) in broken.items():
        fails_with_one_line(["run", *SMALL, "--planners", f"astar,{name}", "--out", str(tmp_path / name)], f"planner {name!r}", why)
        with pytest.raises(planners.PlannerLoadError, match=why):
            planners.make(name)
    assert not any(tmp_path.iterdir())
    listed = CliRunner().invoke(cli, ["list"], terminal_width=400)
    assert listed.exit_code == 0, listed.output
    infos = planners.available()
    assert infos["broken-check"].error.startswith("unavailable_reason() raised ModuleNotFoundError")
    assert all(why in infos[name].error for name, (_, why) in broken.items())
