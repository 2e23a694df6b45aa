"""``compare run --suite FILE.scen``: MovingAI problems run as stored, scored on the exact optimum, the file's optimum kept.

Independent checks: optima by networkx on the move rule (tests/reference.py),
the file's own optimal lengths read line by line with plain Python, the
selection rule restated from docs/suites.md, suboptimality and times
recomputed from the exported rows, the OMPL log read back by OMPL's parser.
"""

from __future__ import annotations

import csv
import math
import sqlite3
from contextlib import closing
from pathlib import Path

import numpy as np
import pytest
from cli_checks import fails_with_one_line
from click.testing import CliRunner
from reference import networkx_costs_to

from compare.cli.main import cli
from compare.suites.scenario import ScenarioSuite, family_of_map, parse_buckets
from terrain import load_movingai

DATA = Path(__file__).parent / "data" / "movingai"
SCEN = DATA / "den312d.map.scen"
#: the main run's selection: buckets 2, 3 and 20 (30 problems), of which 6 spread over the file's order
BUCKETS, MAX_PROBLEMS = "2:4,20", 6
PLANNERS = ("dijkstra", "astar", "theta_star")

# A hand-written 4 x 6 map; the scenario's first three problems share the goal (x 5, y 0).
TINY_MAP = "type octile\nheight 4\nwidth 6\nmap\n......\n.@@@..\n......\n@.....\n"
TINY_SCEN = [
    (0, 0, 0, 5, 0),
    (1, 2, 3, 5, 0),
    (0, 4, 3, 0, 2),
    (0, 3, 2, 5, 0),
    (1, 1, 3, 0, 0),
]  # (bucket, start x, start y, goal x, goal y)


def _file_problems(path: Path) -> list[dict]:
    """The problems of a .scen file, read with plain string handling (not terrain.movingai)."""
    out = []
    for line in path.read_text().splitlines()[1:]:
        if line.strip():
            f = line.split("\t")
            out.append(
                {"bucket": int(f[0]), "start": (int(f[5]), int(f[4])), "goal": (int(f[7]), int(f[6])), "optimal": float(f[8])}
            )
    return out


def _write_scen(folder: Path, map_name: str, problems: list[tuple[int, int, int, int, int]], lengths: list[float],
                size: tuple[int, int]) -> Path:  # fmt: skip
    lines = ["version 1"] + [
        f"{b}\t{map_name}\t{size[1]}\t{size[0]}\t{sx}\t{sy}\t{gx}\t{gy}\t{length:.8f}"
        for (b, sx, sy, gx, gy), length in zip(problems, lengths)
    ]
    path = folder / f"{map_name}.scen"
    path.write_text("\n".join(lines) + "\n")
    return path


def _run(*args: str) -> str:
    result = CliRunner().invoke(cli, ["run", "--workers", "1", *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def _rows(db: Path, sql: str) -> list[tuple]:
    with closing(sqlite3.connect(db)) as connection:
        return connection.execute(sql).fetchall()


def _csv(path: Path) -> list[dict]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("scenarios") / "run"
    _run(
        "--suite",
        str(SCEN),
        "--buckets",
        BUCKETS,
        "--max-problems",
        str(MAX_PROBLEMS),
        "--planners",
        ",".join(PLANNERS),
        "--out",
        str(out),
    )
    return out


def _expected_selection() -> list[int]:
    """docs/suites.md: the problems of the buckets, then MAX_PROBLEMS of them at positions floor(i * n / MAX_PROBLEMS)."""
    problems = _file_problems(SCEN)
    chosen = [i for i, p in enumerate(problems) if 2 <= p["bucket"] < 4 or p["bucket"] == 20]
    return [chosen[i * len(chosen) // MAX_PROBLEMS] for i in range(MAX_PROBLEMS)]


def test_the_selected_problems_and_only_they_are_run_by_every_planner(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    expected = _expected_selection()
    assert len(set(expected)) == MAX_PROBLEMS
    stored = [i for (i,) in _rows(db, "SELECT scenario_index FROM scenario_queries ORDER BY scenario_index")]
    assert stored == expected
    buckets = {p["bucket"] for i, p in enumerate(_file_problems(SCEN)) if i in expected}
    assert buckets == {2, 3, 20}  # spread over the file's order, the selection reaches every chosen bucket
    per_planner = _rows(db, "SELECT p.label, COUNT(*), SUM(x.success) FROM results x JOIN runs r ON r.id = x.run_id"
                            " JOIN planners p ON p.id = r.planner_id GROUP BY p.label")  # fmt: skip
    assert sorted(per_planner) == sorted((label, MAX_PROBLEMS, MAX_PROBLEMS) for label in PLANNERS)
    assert {k for (k,) in _rows(db, "SELECT DISTINCT k FROM runs")} == {1}  # every benchmark goal is its own


def test_stored_queries_are_the_file_problems_with_the_file_optimum_beside_the_exact_one(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    problems = _file_problems(SCEN)
    cost = load_movingai(DATA / "den312d.map").cost
    rows = _rows(db, "SELECT s.scenario_index, q.band, q.start_row, q.start_col, q.goal_row, q.goal_col, q.optimum,"
                     " s.scenario_optimum, s.data_error FROM scenario_queries s JOIN queries q USING (map_index, goal_index, rover_index)")  # fmt: skip
    assert len(rows) == MAX_PROBLEMS
    for index, band, sr, sc, gr, gc, optimum, stated, error in rows:
        problem = problems[index]
        assert (band, (sr, sc), (gr, gc)) == (problem["bucket"], problem["start"], problem["goal"])
        assert stated == problem["optimal"]
        assert math.isclose(optimum, networkx_costs_to(cost, (gr, gc))[sr, sc], rel_tol=1e-12)
        assert abs(optimum - stated) < 1e-6 and error == 0  # the real file agrees with the exact optimum


def test_suboptimality_and_times_agree_with_the_stored_rows(experiment: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["export", str(experiment), "--csv", "--ompl", "--to", str(tmp_path)])
    assert result.exit_code == 0, result.output
    queries = _csv(tmp_path / "queries.csv")
    assert {"suboptimality", "scenario_index", "scenario_optimum", "data_error"} <= set(queries[0])
    aggregates = {
        (a["planner"], a["metric"]): float(a["value"]) for a in _csv(tmp_path / "aggregates.csv") if a["family"] == "all"
    }
    cost = load_movingai(DATA / "den312d.map").cost
    for label in PLANNERS:
        mine = [q for q in queries if q["planner"] == label]
        exact = [
            networkx_costs_to(cost, (int(q["goal_row"]), int(q["goal_col"])))[int(q["start_row"]), int(q["start_col"])]
            for q in mine
        ]
        subopt = [float(q["cost"]) / e - 1 for q, e in zip(mine, exact)]
        for q, s in zip(mine, subopt):
            assert math.isclose(float(q["suboptimality"]), s, abs_tol=1e-12)
        assert math.isclose(aggregates[(label, "suboptimality_solved")], np.mean(subopt), abs_tol=1e-12)
    assert (
        max(abs(v) for (label, metric), v in aggregates.items() if metric == "suboptimality_solved" and label != "theta_star")
        < 1e-12
    )
    assert aggregates[("theta_star", "suboptimality_solved")] < -1e-3  # any-angle paths are shorter than the 8-connected optimum

    runs = _csv(tmp_path / "runs.csv")
    assert {"prefix_s", "query_s", "first20_s"} <= set(runs[0])
    for run in runs:
        setup, planning = float(run["setup_s"]), float(run["planning_s"])
        assert math.isclose(float(run["query_s"]), (setup + planning) / int(run["k"]))
        if run["planner"] == "dijkstra":  # tagged path_prefix: its first moves are timed on their own
            assert math.isclose(float(run["first20_s"]), setup + float(run["prefix_s"]))
        else:  # whole paths only: the first moves come with the whole path
            assert run["prefix_s"] == "" and math.isclose(float(run["first20_s"]), setup + planning)
    for label in PLANNERS:
        times = sorted(float(r["first20_s"]) * 1e3 for r in runs if r["planner"] == label)
        assert math.isclose(aggregates[(label, "first20_ms")], times[(len(times) - 1) // 2])  # the lower median

    from ompl.tools import readBenchmarkLog

    arena = tmp_path / "arena.db"
    log = next(tmp_path.glob("*_K1.log"))
    readBenchmarkLog(str(arena), [str(log)], False)
    columns = {row[1] for row in _rows(arena, "PRAGMA table_info(runs)")}
    assert {"suboptimality", "first_moves_time"} <= columns  # the parser joins words with _
    stored = _rows(arena, "SELECT c.name, r.suboptimality FROM runs r JOIN plannerConfigs c ON c.id = r.plannerid")
    mean = {label: np.mean([s for name, s in stored if name == label]) for label in PLANNERS}
    assert all(math.isclose(mean[label], aggregates[(label, "suboptimality_solved")], abs_tol=1e-8) for label in PLANNERS)


def test_only_the_longest_problem_keeps_its_paths_for_the_figure(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    kept = _rows(db, "SELECT DISTINCT s.scenario_index FROM paths p JOIN runs r ON r.id = p.run_id JOIN scenario_queries s"
                     " ON s.map_index = r.map_index AND s.goal_index = r.goal_index AND s.rover_index = p.rover_index")  # fmt: skip
    problems = _file_problems(SCEN)
    longest = max(_expected_selection(), key=lambda i: problems[i]["optimal"])
    assert kept == [(longest,)]
    assert _rows(db, "SELECT COUNT(*) FROM paths") == [(len(PLANNERS),)]


def test_report_lists_the_files_and_the_new_metrics(experiment: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["report", str(experiment), "--to", str(tmp_path)])
    assert result.exit_code == 0, result.output
    page = (tmp_path / "report.md").read_text()
    assert "## Scenario files" in page and "den312d.map.scen" in page and f"{MAX_PROBLEMS} of 290" in page
    assert "no data error" in page
    assert "suboptimality (solved)" in page and "first 20 moves ms" in page
    astar = next(line for line in page.splitlines() if line.startswith("| astar | 1 |") and "(whole)" in line)
    assert astar and not any("(whole)" in line for line in page.splitlines() if line.startswith("| dijkstra | 1 |"))
    assert "(its longest scenario problem)" in page and (tmp_path / "figures" / "paths_map0.png").is_file()


def test_a_wrong_optimal_length_is_reported_as_a_data_error(tmp_path: Path) -> None:
    folder = tmp_path / "edited"
    folder.mkdir()
    (folder / "den312d.map").write_bytes((DATA / "den312d.map").read_bytes())
    lines = SCEN.read_text().splitlines()[:6]  # the header and the first five problems
    fields = lines[3].split("\t")
    fields[8] = f"{float(fields[8]) + 0.5:.8f}"  # problem 2 now states a length half a cell too long
    lines[3] = "\t".join(fields)
    (folder / "den312d.map.scen").write_text("\n".join(lines) + "\n")
    out = tmp_path / "run"
    output = _run("--suite", str(folder), "--planners", "dijkstra", "--out", str(out))
    assert "data error" in output and "1 scenario problem" in output
    rows = _rows(out / "results.sqlite", "SELECT s.scenario_index, s.scenario_optimum, s.data_error, q.optimum, x.ratio"
                                         " FROM scenario_queries s JOIN queries q USING (map_index, goal_index, rover_index)"
                                         " JOIN runs r ON r.map_index = s.map_index AND r.goal_index = s.goal_index"
                                         " JOIN results x ON x.run_id = r.id AND x.rover_index = s.rover_index ORDER BY 1")  # fmt: skip
    assert [(index, error) for index, _, error, _, _ in rows] == [(0, 0), (1, 0), (2, 1), (3, 0), (4, 0)]
    index, stated, _, exact, ratio = rows[2]
    assert stated == float(fields[8]) and abs(stated - exact - 0.5) < 1e-6
    assert ratio == 1.0  # scored against the exact optimum, not the file's
    report = CliRunner().invoke(cli, ["report", str(out)])
    assert report.exit_code == 0, report.output
    page = (out / "report.md").read_text()
    assert "**Data errors: 1 problem(s)**" in page and "| den312d.map.scen | 2 | 0 | " in page
    export = CliRunner().invoke(cli, ["export", str(out), "--csv", "--to", str(tmp_path / "csv")])
    assert export.exit_code == 0, export.output
    flagged = [q["scenario_index"] for q in _csv(tmp_path / "csv" / "queries.csv") if q["data_error"] == "1"]
    assert flagged == ["2"]


def test_problems_sharing_a_goal_are_one_task_that_keeps_each_problem(tmp_path: Path) -> None:
    (tmp_path / "tiny.map").write_text(TINY_MAP)
    world = load_movingai(tmp_path / "tiny.map")
    exact = [networkx_costs_to(world.cost, (gy, gx))[sy, sx] for _, sx, sy, gx, gy in TINY_SCEN]
    scen = _write_scen(tmp_path, "tiny.map", TINY_SCEN, exact, world.shape)
    out = tmp_path / "run"
    _run("--suite", str(scen), "--planners", "dijkstra", "--out", str(out))
    db = out / "results.sqlite"
    tasks = _rows(db, "SELECT goal_index, k FROM runs ORDER BY goal_index")
    assert tasks == [(0, 3), (1, 1), (2, 1)]  # goals in order of first appearance, K = the problems sharing each
    stored = _rows(db, "SELECT s.scenario_index, q.goal_index, q.rover_index, q.band, q.start_row, q.start_col, q.goal_row,"
                       " q.goal_col, q.optimum, s.data_error FROM scenario_queries s JOIN queries q USING"
                       " (map_index, goal_index, rover_index) ORDER BY s.scenario_index")  # fmt: skip
    assert [row[0] for row in stored] == [0, 1, 2, 3, 4]  # every problem once
    assert [(row[1], row[2]) for row in stored] == [(0, 0), (0, 1), (1, 0), (0, 2), (2, 0)]  # file order within a goal
    for (b, sx, sy, gx, gy), e, row in zip(TINY_SCEN, exact, stored):
        assert row[3:8] == (b, sy, sx, gy, gx) and math.isclose(row[8], e) and row[9] == 0
    solved = _rows(db, "SELECT SUM(success), COUNT(*) FROM results")[0]
    assert solved == (5, 5)


def test_a_start_on_its_goal_is_solved_at_the_optimum(tmp_path: Path) -> None:
    (tmp_path / "tiny.map").write_text(TINY_MAP)
    scen = _write_scen(tmp_path, "tiny.map", [(0, 2, 2, 2, 2)], [0.0], (4, 6))
    out = tmp_path / "run"
    _run("--suite", str(scen), "--planners", "dijkstra", "--out", str(out))
    assert _rows(out / "results.sqlite", "SELECT success, cost, ratio, optimal FROM results") == [(1, 0.0, 1.0, 1)]


def test_suite_id_follows_content_and_selection_and_a_changed_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "tiny.map").write_text(TINY_MAP)
    exact = [networkx_costs_to(load_movingai(tmp_path / "tiny.map").cost, (gy, gx))[sy, sx] for _, sx, sy, gx, gy in TINY_SCEN]
    scen = _write_scen(tmp_path, "tiny.map", TINY_SCEN, exact, (4, 6))
    first = ScenarioSuite(scen)
    assert ScenarioSuite(scen).id == first.id and first.id.startswith("scen-tiny-")
    assert ScenarioSuite(scen, parse_buckets("1")).id != first.id
    assert ScenarioSuite(scen, parse_buckets("0:1")).id == ScenarioSuite(scen, parse_buckets("0")).id  # one selection, one id
    record = first.record()["maps"][0]
    assert record["scenario"] == "tiny.map.scen" and record["map"] == "tiny.map" and len(record["map_sha256"]) == 64
    out = tmp_path / "run"
    _run("--suite", str(scen), "--planners", "dijkstra", "--out", str(out))
    (tmp_path / "tiny.map").write_text(TINY_MAP.replace("@.....", "@....."[::-1]))  # same size, another map
    assert ScenarioSuite(scen).id != first.id
    fails_with_one_line(["run", "--suite", str(scen), "--planners", "dijkstra", "--out", str(out)], "holds another experiment")


def test_a_directory_runs_its_scenario_files_in_name_order(tmp_path: Path) -> None:
    (tmp_path / "b.map").write_text(TINY_MAP)
    (tmp_path / "a.map").write_text(TINY_MAP)
    _write_scen(tmp_path, "b.map", TINY_SCEN[:2], [5.0, 5.0], (4, 6))
    _write_scen(tmp_path, "a.map", TINY_SCEN[2:3], [4.0], (4, 6))
    suite = ScenarioSuite(tmp_path)
    assert [m["scenario"] for m in suite.record()["maps"]] == ["a.map.scen", "b.map.scen"]
    assert suite.max_maps == 2 and [suite.rovers_per_goal_of(i) for i in range(2)] == [(1,), (2,)]
    assert [suite.family_of(i) for i in range(2)] == ["a", "b"]


def test_families_of_the_benchmark_sets() -> None:
    names = {"random512-25-0.map": "random", "maze512-4-9.map": "maze", "32room_000.map": "room", "Berlin_0_512.map": "street",
             "den312d.map": "den312d", "AR0011SR.map": "AR0011SR"}  # fmt: skip
    assert {name: family_of_map(name) for name in names} == names


def test_bucket_syntax_merges_ranges_into_one_spelling() -> None:
    assert parse_buckets("10:15,15:20").text() == parse_buckets("10:20").text() == "10:20"
    assert parse_buckets("3,4,5").text() == "3:6"
    assert parse_buckets("50:,60").text() == "50:" and parse_buckets(":5").text() == "0:5"
    assert parse_buckets("7").contains(np.array([6, 7, 8])).tolist() == [False, True, False]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--buckets", "5:3"], ("--buckets", "'5:3'", "0 <= low < high")),
        (["--buckets", "ten"], ("--buckets", "'ten' is not a bucket")),
        (["--buckets", "1,,2"], ("--buckets", "has an empty entry")),
        (["--buckets", "-2"], ("--buckets", "negative")),
        (["--buckets", "500:"], ("--buckets 500:", "selects no problem", "from 0 to 28")),
        (["--max-problems", "0"], ("'--max-problems'", "x>=1")),
        (["--rovers", "4"], ("--rovers does not apply",)),
        (["--maps", "2"], ("has 1 maps; --maps 2 asks for more",)),
    ],
)
def test_bad_selection_exits_2_with_one_line(args: list[str], expected: tuple[str, ...], tmp_path: Path) -> None:
    fails_with_one_line(["run", "--suite", str(SCEN), *args, "--out", str(tmp_path / "never")], *expected)
    assert not (tmp_path / "never").exists()


def test_a_selection_on_a_generated_suite_is_refused(tmp_path: Path) -> None:
    fails_with_one_line(
        ["run", "--suite", "grid16-v1", "--buckets", "3", "--out", str(tmp_path / "x")], "--suite grid16-v1 is not a .scen"
    )


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda scen, map_: map_.unlink(), ("names the map 'den312d.map'", "is missing")),
        (lambda scen, map_: scen.write_text("version 1\n0\tden312d.map\t65\t81\t1\n"), ("line 2", "5 fields")),
        (lambda scen, map_: scen.write_text("version 7\n"), ("line 1", "expected 'version 1'")),
        (lambda scen, map_: scen.write_text("version 1\n0\tden312d.map\t60\t81\t1\t1\t2\t2\t1.4\n"), ("is for a 81x60 map",)),
        (
            lambda scen, map_: map_.write_text("type octile\nheight 2\nwidth 2\nmap\n..\n.X\n"),
            ("line 6", "unknown terrain character"),
        ),
    ],
    ids=["missing map", "short line", "other version", "other size", "bad map character"],
)
def test_bad_scenario_or_map_files_exit_2_with_one_line(edit: object, expected: tuple[str, ...], tmp_path: Path) -> None:
    scen, map_ = tmp_path / "den312d.map.scen", tmp_path / "den312d.map"
    scen.write_bytes(SCEN.read_bytes())
    map_.write_bytes((DATA / "den312d.map").read_bytes())
    edit(scen, map_)
    fails_with_one_line(["run", "--suite", str(scen), "--out", str(tmp_path / "never")], *expected)
    assert not (tmp_path / "never").exists()


def test_a_directory_without_scenario_files_is_still_read_as_a_dataset(tmp_path: Path) -> None:
    fails_with_one_line(["run", "--suite", str(tmp_path), "--out", str(tmp_path / "x")], "not a usable expert dataset")


def test_a_problem_the_exact_search_cannot_solve_is_a_data_error(tmp_path: Path) -> None:
    (tmp_path / "wall.map").write_text("type octile\nheight 3\nwidth 3\nmap\n.@.\n.@.\n.@.\n")
    scen = _write_scen(tmp_path, "wall.map", [(0, 0, 0, 2, 0)], [2.0], (3, 3))
    out = tmp_path / "run"
    _run("--suite", str(scen), "--planners", "dijkstra", "--out", str(out))
    db = out / "results.sqlite"
    assert _rows(db, "SELECT data_error, scenario_optimum FROM scenario_queries") == [(1, 2.0)]
    assert _rows(db, "SELECT status, success FROM results") == [("no_path", 0)]
