"""An expert dataset's test split as a harness suite: the stored maps, goals and starts, nothing resampled."""

from __future__ import annotations

import sqlite3
from contextlib import closing
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from compare.cli.main import cli
from compare.suites.dataset import DatasetSuite
from compare.suites.queries import QuerySamplingError
from compare.suites.registry import get_suite
from learned.datasets import build_dataset, open_dataset, preset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("suite") / "tiny"
    build_dataset(preset("tiny-grid16", maps=21), out, workers=1, preset_name="tiny-grid16")
    return out


def test_suite_serves_the_test_split_as_stored(dataset: Path) -> None:
    suite = get_suite(str(dataset))
    data = open_dataset(dataset)
    test = data.indices("test")
    assert isinstance(suite, DatasetSuite) and suite.max_maps == suite.default_maps == len(test) > 0
    assert suite.goals_per_map == data.goals_per_map and suite.max_rovers == data.starts_per_goal
    for index, map_index in enumerate(test):
        sample = data[int(map_index)]
        world = suite.terrain(index, seed=123)  # the seed cannot change a stored map
        np.testing.assert_array_equal(world.cost, sample.terrain.cost)
        queries = suite.queries(index, world, 0, data.starts_per_goal)
        assert [q.goal for q in queries] == [tuple(int(v) for v in g) for g in sample.goal]
        for q, starts, field in zip(queries, sample.start, sample.cost_to_go):
            np.testing.assert_array_equal(q.starts, starts)
            # the harness's optimum agrees with the dataset's own exact cost-to-go
            np.testing.assert_allclose(q.optimum, field[starts[:, 0], starts[:, 1]], rtol=1e-9)


def test_suite_refuses_more_maps_or_rovers_than_stored(dataset: Path, tmp_path: Path) -> None:
    suite = DatasetSuite(dataset)
    with pytest.raises(QuerySamplingError, match="starts per goal"):
        suite.queries(0, suite.terrain(0, 0), 0, suite.max_rovers + 1)
    for option, value, expected in (("--maps", suite.max_maps + 1, "maps; --maps"), ("--rovers", suite.max_rovers + 1, "starts per goal")):
        result = CliRunner().invoke(cli, ["run", "--planners", "astar", "--suite", str(dataset), option, str(value),
                                          "--out", str(tmp_path / option.strip("-"))])  # fmt: skip
        assert result.exit_code == 2 and expected in result.output and "Traceback" not in result.output, result.output


def test_a_directory_that_is_not_a_dataset_is_refused(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["run", "--suite", str(tmp_path), "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "not a usable expert dataset" in result.output, result.output


def test_compare_run_on_a_dataset_plans_its_queries_and_records_the_dataset(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["run", "--planners", "astar,dijkstra", "--suite", str(dataset), "--workers", "1", "--out", str(out)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    with closing(sqlite3.connect(out / "results.sqlite")) as db:
        stored = db.execute("SELECT start_row, start_col FROM queries ORDER BY map_index, goal_index, rover_index").fetchall()
        solved = db.execute("SELECT COUNT(*) FROM results WHERE success = 1").fetchone()[0]
        command = db.execute("SELECT command FROM experiment").fetchone()[0]
    suite = DatasetSuite(dataset)
    expected = [tuple(s) for i in range(suite.max_maps) for q in suite.queries(i, suite.terrain(i, 0), 0, suite.max_rovers) for s in q.starts]
    assert stored == expected
    assert solved == 2 * len(expected)
    assert str(dataset) in command  # the recorded command runs again as written
    again = CliRunner().invoke(cli, args)
    assert again.exit_code == 0 and "0 tasks run" in again.output, again.output
