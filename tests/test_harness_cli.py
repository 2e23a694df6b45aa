"""Bad input to ``compare run / report / export / list --suites``: exit code 2, one line, no traceback."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from cli_checks import fails_with_one_line
from click.testing import CliRunner

import planners
from compare.cli import run as run_cli
from compare.cli.main import cli
from compare.cli.specs import PlannerSpecError, parse_planners
from compare.suites import registry as suites
from planners import PlannerSpec, registry


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--planners", "astr"], ("unknown planner 'astr'", "did you mean astar")),
        (["--suite", "grid46-v1"], ("unknown suite 'grid46-v1'", "did you mean grid64-v1")),
        (["--suite", ""], ("an empty suite name", "grid64-v1")),
        (["--suite", __file__], ("is a file but not a MovingAI .scen file",)),
        (["--planners", "astar:weight=2"], ("planner 'astar' has no parameter 'weight'", "it takes no parameters")),
        (["--planners", "rrtstar:rnage=2"], ("has no parameter 'rnage'", "it takes range")),
        (["--planners", "astar:weight"], ("parameter 'weight' must look like name=value",)),
        (["--planners", "astar,,dijkstra"], ("empty entry",)),
        (["--planners", "astar,astar"], ("'astar' is listed twice",)),
        (["--planners", "rrtstar:range=2,range=3"], ("planner 'rrtstar': parameter 'range' is given twice",)),
        (["--planners", "rrtstar:range=2,rrtstar:range=2.0"], ("'rrtstar:range=2.0' (the same as 'rrtstar:range=2') is listed twice",)),
        (["--planners", "weight=2,astar"], ("comes before any planner name",)),
        (["--maps", "0"], ("'--maps'", "0 is not in the range x>=1")),
        (["--budget", "-1"], ("'--budget'", "0<x<=3600")),
        (["--workers", "0"], ("'--workers'", "x>=1")),
        (["--seed", "-3"], ("'--seed'", "0<=x<=")),
        (["--rovers", "0,10"], ("'--rovers'", "every rover count must be >= 1")),
        (["--rovers", "ten"], ("'--rovers'", "comma-separated list of positive integers")),
        (["--map", "guessed"], ("'--map'", "'oracle', 'perceived'")),
        (["--baseline", "dijkstar"], ("--baseline 'dijkstar' is not among the planners",)),
        (["--device", "tpu"], ("--device 'tpu': expected auto, cpu, cuda, cuda:N or mps",)),
        (["--device", "cudaXYZ"], ("--device 'cudaXYZ': expected auto, cpu, cuda, cuda:N or mps",)),
    ],
)
def test_bad_run_input_exits_2_with_one_line(args: list[str], expected: tuple[str, ...], tmp_path: Path) -> None:
    fails_with_one_line(["run", *args, "--out", str(tmp_path / "never")], *expected)
    assert not (tmp_path / "never").exists()  # nothing was started


def test_invalid_parameter_value_names_the_parameter_and_range(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(registry, "_extra", dict(registry._extra))  # the registration ends with the test
    planners.register("slow", "harness_planners:SlowPlanner")
    fails_with_one_line(["run", "--planners", "slow:delay=-1", "--out", str(tmp_path / "x")], "planner 'slow'", "delay must be", "[0, 60]", "-1")


def test_unavailable_suite_says_why(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    missing = suites.GeneratedSuite("nowhere-v1", "test", (suites.Family("x", "no-such-generator-v1"),), 1, 1, 1)
    monkeypatch.setitem(suites._SUITES, missing.id, missing)
    fails_with_one_line(["run", "--suite", "nowhere-v1", "--out", str(tmp_path / "x")], "cannot run here", "no-such-generator-v1")
    listing = CliRunner().invoke(cli, ["list", "--suites"], terminal_width=250)
    assert listing.exit_code == 0 and "unavailable" in listing.output


def test_another_experiment_in_the_same_directory_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "exp"
    first = CliRunner().invoke(cli, ["run", "--suite", "grid16-v1", "--maps", "1", "--planners", "dijkstra", "--workers", "1", "--out", str(out)])
    assert first.exit_code == 0, first.output
    fails_with_one_line(["run", "--suite", "grid16-v1", "--maps", "1", "--seed", "7", "--planners", "dijkstra", "--out", str(out)],
           "holds another experiment", "seed 0 there, 7 now", "--out")  # fmt: skip
    fails_with_one_line(["report", str(out), "--baseline", "astar"], "not a planner of this experiment")
    fails_with_one_line(["export", str(out)], "--csv, --ompl")


def test_report_and_export_of_a_directory_without_results(tmp_path: Path) -> None:
    fails_with_one_line(["report", str(tmp_path)], "no results in")
    fails_with_one_line(["export", str(tmp_path), "--csv"], "no results in")
    (tmp_path / "results.sqlite").write_text("not a database")
    fails_with_one_line(["report", str(tmp_path)], "is not a roverbench results file")


def test_list_suites_and_cli_defaults_match_the_registry() -> None:
    result = CliRunner().invoke(cli, ["list", "--suites"], terminal_width=250)
    assert result.exit_code == 0
    for suite_id in ("grid64-v1", "mixed64-v1", "maze28-v1", "mars128-v1", "grid16-v1"):
        assert suite_id in result.output
    assert run_cli.DEFAULT_SUITE == suites.DEFAULT_SUITE


def test_planner_list_grammar() -> None:
    assert parse_planners("astar,rrtstar:range=2,goal_bias=0.1,dijkstra") == [
        ("astar", {}), ("rrtstar", {"range": 2, "goal_bias": 0.1}), ("dijkstra", {}),
    ]  # fmt: skip
    assert parse_planners("dbcnn:device=cuda:0,weights=run/w.safetensors,max_steps=none") == [
        ("dbcnn", {"device": "cuda:0", "weights": "run/w.safetensors", "max_steps": None}),
    ]
    assert parse_planners("x:flag=true") == [("x", {"flag": True})]
    spec = PlannerSpec("dbcnn", {"weights": "runs/grid/dbcnn/weights.safetensors"})
    assert spec.label == "dbcnn:weights=runs/grid/dbcnn/weights.safetensors"
    assert replace(spec, alias="dbcnn-small").label == "dbcnn-small"
    with pytest.raises(PlannerSpecError, match="nothing follows"):
        parse_planners("astar:")
