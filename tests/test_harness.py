"""End-to-end ``compare run``: the stored experiment, its metrics, isolation of broken planners, resumption.

Independent checks: optima against networkx on the regenerated maps, costs
of the stored paths recomputed with plain Python, aggregates against direct
means of the stored rows, the OMPL log read back by OMPL's own parser.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from reference import networkx_costs_to

import planners
import terrain
from compare.cli.main import cli
from compare.results.summary import CONTENTION_FACTOR
from compare.suites.registry import get_suite
from planners import registry
from planners.child_processes import usable_cpus

TESTS = Path(__file__).parent
SUITE = "grid16-v1"
MAPS = 3
ROVERS = (1, 4)
PLANNERS = ("astar", "dijkstra", "theta_star", "valued")


def _register(name: str, cls: str) -> None:
    planners.register(name, f"harness_planners:{cls}", replace=True)


#: The broken planners registered here must not outlive the test that needs them.
pytestmark = pytest.mark.usefixtures("private_registry")


def _run(*args: str) -> object:
    result = CliRunner().invoke(cli, ["run", *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result


def _rows(db: Path, sql: str, *params: object) -> list[tuple]:
    with sqlite3.connect(db) as connection:
        return connection.execute(sql, params).fetchall()


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("harness") / "run"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(registry, "_extra", dict(registry._extra))
        _register("valued", "ValueMapPlanner")
        _run("--suite", SUITE, "--maps", str(MAPS), "--rovers", ",".join(map(str, ROVERS)), "--planners", ",".join(PLANNERS),
             "--workers", "2", "--out", str(out))  # fmt: skip
    return out


def test_every_task_and_query_is_stored(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    goals = get_suite(SUITE).goals_per_map
    assert _rows(db, "SELECT COUNT(*) FROM runs")[0][0] == len(PLANNERS) * MAPS * goals * len(ROVERS)
    assert _rows(db, "SELECT COUNT(*) FROM results")[0][0] == len(PLANNERS) * MAPS * goals * sum(ROVERS)
    assert _rows(db, "SELECT COUNT(*) FROM queries")[0][0] == MAPS * goals * max(ROVERS)
    assert _rows(db, "SELECT DISTINCT status FROM runs") == [("done",)]
    assert [r[0] for r in _rows(db, "SELECT label FROM planners ORDER BY position")] == list(PLANNERS)
    invocation = _rows(db, "SELECT outcome, tasks_run FROM invocations")
    assert invocation == [("finished", len(PLANNERS) * MAPS * goals * len(ROVERS))]
    experiment_row = _rows(db, "SELECT suite_id, seed, maps, rovers_json, map_mode, versions_json, host_json FROM experiment")[0]
    assert experiment_row[:5] == (SUITE, 0, MAPS, "[1, 4]", "oracle")
    assert json.loads(experiment_row[5])["numpy"] == np.__version__
    assert json.loads(experiment_row[6])["cpus"] == os.cpu_count()
    workers: dict[str, set] = {}
    for label, pid, peak, method in _rows(db, "SELECT p.label, r.worker_pid, r.peak_rss_bytes, r.rss_method FROM runs r"
                                              " JOIN planners p ON p.id = r.planner_id"):  # fmt: skip
        workers.setdefault(label, set()).add(pid)
        assert peak > 0 and method in ("task", "process")
    assert sum(len(p) for p in workers.values()) == len(set().union(*workers.values()))  # a worker serves one planner


def test_queries_are_shared_reachable_and_their_optima_exact(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    suite = get_suite(SUITE)
    for map_index in range(MAPS):
        world = suite.terrain(map_index, 0)
        rows = _rows(db, "SELECT goal_row, goal_col, start_row, start_col, optimum FROM queries WHERE map_index = ?", map_index)
        for goal in {(r[0], r[1]) for r in rows}:
            exact = networkx_costs_to(world.cost, goal)
            for _, _, sr, sc, optimum in (r for r in rows if (r[0], r[1]) == goal):
                assert (sr, sc) != goal and math.isfinite(exact[sr, sc])
                assert math.isclose(optimum, exact[sr, sc], rel_tol=1e-9)
    # every planner answered exactly the same (map, goal, rover) queries at each K
    sets = {}
    for label in PLANNERS:
        sets[label] = _rows(
            db, "SELECT r.k, r.map_index, r.goal_index, x.rover_index FROM results x JOIN runs r ON r.id = x.run_id"
            " JOIN planners p ON p.id = r.planner_id WHERE p.label = ? ORDER BY 1, 2, 3, 4", label,
        )  # fmt: skip
    assert all(s == sets["astar"] for s in sets.values())


def _reference_cell_cost(cost: np.ndarray, cells: np.ndarray) -> float:
    total = 0.0
    for (r0, c0), (r1, c1) in zip(cells[:-1], cells[1:]):
        total += math.hypot(r1 - r0, c1 - c0) * (cost[int(r0), int(c0)] + cost[int(r1), int(c1)]) / 2
    return total


def _reference_polyline_cost(cost: np.ndarray, points: np.ndarray, steps: int = 4000) -> float:
    total = 0.0
    for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
        t = (np.arange(steps) + 0.5) / steps
        xs, ys = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        total += math.hypot(x1 - x0, y1 - y0) * float(cost[ys.astype(int), xs.astype(int)].mean())
    return total


def test_exact_planners_optimal_and_stored_paths_cost_what_is_recorded(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    per_planner = dict(
        _rows(db, "SELECT p.label, MIN(x.success) * MIN(x.optimal) FROM results x JOIN runs r ON r.id = x.run_id"
                  " JOIN planners p ON p.id = r.planner_id WHERE p.label != 'theta_star' GROUP BY p.label")  # fmt: skip
    )
    assert per_planner == {label: 1 for label in PLANNERS if label != "theta_star"}  # every query solved at the optimum
    theta = _rows(db, "SELECT x.success, x.optimal, x.ratio FROM results x JOIN runs r ON r.id = x.run_id"
                      " JOIN planners p ON p.id = r.planner_id WHERE p.label = 'theta_star'")  # fmt: skip
    assert all(success == 1 and optimal == (ratio >= 1 - 1e-9) for success, optimal, ratio in theta)  # below it: not optimal
    ratios = _rows(db, "SELECT p.label, MAX(x.ratio), MIN(x.ratio) FROM results x JOIN runs r ON r.id = x.run_id"
                       " JOIN planners p ON p.id = r.planner_id GROUP BY p.label")  # fmt: skip
    for label, high, low in ratios:
        if label == "theta_star":
            assert high <= 1 + 1e-9 and low < 1  # any-angle paths beat the 8-connected optimum somewhere
        else:
            assert math.isclose(high, 1.0, rel_tol=1e-9) and math.isclose(low, 1.0, rel_tol=1e-9)
    suite = get_suite(SUITE)
    checked = 0
    for kind, points_json, map_index, cost in _rows(
        db, "SELECT s.kind, s.points_json, r.map_index, x.cost FROM paths s JOIN runs r ON r.id = s.run_id"
            " JOIN results x ON x.run_id = s.run_id AND x.rover_index = s.rover_index",
    ):  # fmt: skip
        world = suite.terrain(map_index, 0)
        points = np.array(json.loads(points_json), dtype=float)
        expected = _reference_cell_cost(world.cost, points) if kind == "cells" else _reference_polyline_cost(world.cost, points)
        assert math.isclose(cost, expected, rel_tol=1e-9 if kind == "cells" else 1e-3)
        checked += 1
    assert checked >= MAPS * len(PLANNERS)


def test_aggregates_equal_direct_means_and_carry_intervals(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    for label in PLANNERS:
        for k in ROVERS:
            rows = _rows(
                db, "SELECT x.success, x.optimal, x.ratio FROM results x JOIN runs r ON r.id = x.run_id JOIN planners p"
                " ON p.id = r.planner_id WHERE p.label = ? AND r.k = ?", label, k,
            )  # fmt: skip
            success = np.mean([r[0] for r in rows])
            optimal = np.mean([r[1] for r in rows])
            shorter = np.mean([r[0] == 1 and r[2] < 1 - 1e-9 for r in rows])
            score = np.mean([1 / r[2] if r[0] else 0.0 for r in rows])
            stored = dict((m, (v, lo, hi, n)) for m, v, lo, hi, n in _rows(
                db, "SELECT metric, value, ci_low, ci_high, n FROM aggregates WHERE planner = ? AND k = ? AND family = 'all'", label, k,
            ))  # fmt: skip
            assert math.isclose(stored["success_rate"][0], success) and stored["success_rate"][3] == len(rows)
            assert math.isclose(stored["optimal_rate"][0], optimal) and math.isclose(stored["shorter_rate"][0], shorter)
            assert (shorter > 0) == (label == "theta_star")  # any-angle paths go below the grid optimum, in their own column
            assert math.isclose(stored["score"][0], score, rel_tol=1e-12)
            value, low, high, _ = stored["score"]
            assert low <= value <= high
            assert stored["planning_ms"][0] > 0 and stored["setup_ms"][3] == MAPS * get_suite(SUITE).goals_per_map
    families = {r[0] for r in _rows(db, "SELECT DISTINCT family FROM aggregates")}
    assert families == {"all", "random", "rects"}
    paired = dict(_rows(db, "SELECT planner, value FROM paired WHERE metric = 'score' AND k = 4 AND family = 'all'"))
    assert set(paired) == {"dijkstra", "theta_star", "valued"}  # the baseline is the first planner, astar
    assert paired["theta_star"] > 0 and abs(paired["dijkstra"]) < 1e-9


def test_value_map_hook_is_stored_for_the_sample_maps(experiment: Path) -> None:
    db = experiment / "results.sqlite"
    rows = _rows(
        db, "SELECT r.map_index, r.goal_index, r.k, v.dtype, v.shape_json, v.data FROM value_maps v JOIN runs r ON r.id = v.run_id"
        " JOIN planners p ON p.id = r.planner_id WHERE p.label = 'valued' ORDER BY r.map_index",
    )  # fmt: skip
    assert [(m, g, k) for m, g, k, *_ in rows] == [(m, 0, 1) for m in range(MAPS)]  # the maps and goal the path figures draw
    suite = get_suite(SUITE)
    for map_index, _, _, dtype, shape, data in rows:
        values = np.frombuffer(data, dtype=dtype).reshape(json.loads(shape))
        goal = _rows(db, "SELECT goal_row, goal_col FROM queries WHERE map_index = ? AND goal_index = 0", map_index)[0]
        exact = networkx_costs_to(suite.terrain(map_index, 0).cost, tuple(goal))
        reachable = np.isfinite(exact)
        np.testing.assert_allclose(values[reachable], -exact[reachable], rtol=1e-6)
    assert _rows(db, "SELECT COUNT(*) FROM value_maps v JOIN runs r ON r.id = v.run_id JOIN planners p ON p.id = r.planner_id"
                     " WHERE p.label != 'valued'")[0][0] == 0  # fmt: skip


def test_report_is_self_contained_and_exports_parse(experiment: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["report", str(experiment)])
    assert result.exit_code == 0, result.output
    page = (experiment / "report.html").read_text()
    figures = sorted((experiment / "figures").glob("*.png"))
    names = {f.stem for f in figures}
    assert {"quality", "scaling", "paths_map0", "values_map0"} <= names
    assert page.count("<img ") == len(figures) and page.count("src='data:image/png;base64,") == len(figures)
    assert "src='http" not in page and 'src="http' not in page and "<link" not in page  # nothing fetched from elsewhere
    markdown = (experiment / "report.md").read_text()
    for figure in figures:
        assert f"(figures/{figure.name})" in markdown
    assert "| astar | true map | 1 |" in markdown and "| shorter % |" in markdown

    result = CliRunner().invoke(cli, ["export", str(experiment), "--csv", "--ompl", "--to", str(tmp_path)])
    assert result.exit_code == 0, result.output
    db = experiment / "results.sqlite"
    with (tmp_path / "queries.csv").open() as handle:
        assert sum(1 for _ in handle) - 1 == _rows(db, "SELECT COUNT(*) FROM results")[0][0]
    from ompl.tools import readBenchmarkLog

    arena = tmp_path / "arena.db"
    readBenchmarkLog(str(arena), [str(tmp_path / f"{SUITE}_K4.log")], False)
    solved = dict(_rows(arena, "SELECT c.name, AVG(r.solved) FROM runs r JOIN plannerConfigs c ON c.id = r.plannerid GROUP BY c.name"))
    counts = dict(_rows(arena, "SELECT c.name, COUNT(*) FROM runs r JOIN plannerConfigs c ON c.id = r.plannerid GROUP BY c.name"))
    assert counts == {label: MAPS * get_suite(SUITE).goals_per_map * 4 for label in PLANNERS}
    assert solved == {label: 1.0 for label in PLANNERS}


def test_optimal_and_shorter_come_from_costs_not_the_stored_flag(experiment: Path, tmp_path: Path) -> None:
    def queries(directory: Path, to: Path) -> list[dict]:
        result = CliRunner().invoke(cli, ["export", str(directory), "--csv", "--to", str(to)])
        assert result.exit_code == 0, result.output
        with (to / "queries.csv").open() as handle:
            return list(csv.DictReader(handle))

    now = queries(experiment, tmp_path / "now")
    theta = [q for q in now if q["planner"] == "theta_star"]
    assert any(q["shorter"] == "1" and q["optimal"] == "0" for q in theta)
    assert all(q["shorter"] == "0" for q in now if q["planner"] != "theta_star")
    older = tmp_path / "older"
    shutil.copytree(experiment, older)
    with sqlite3.connect(older / "results.sqlite") as db:
        db.execute("UPDATE results SET optimal = success")  # what runs wrote when a path below the optimum counted as optimal
    assert queries(older, tmp_path / "then") == now


def test_crashing_hanging_and_raising_planners_fail_alone(tmp_path: Path) -> None:
    for name, cls in (("crash", "CrashPlanner"), ("hang", "HangPlanner"), ("raise", "RaisePlanner")):
        _register(name, cls)
    out = tmp_path / "broken"
    _run("--suite", SUITE, "--maps", "1", "--planners", "dijkstra,crash,hang,raise", "--workers", "2",
         "--task-timeout", "8", "--out", str(out))  # fmt: skip
    db = out / "results.sqlite"
    runs = _rows(db, "SELECT p.label, r.status, r.message, r.detail, r.worker_pid FROM runs r JOIN planners p ON p.id = r.planner_id")
    by_planner: dict[str, set] = {}
    for label, status, message, detail, _ in runs:
        by_planner.setdefault(label, set()).add(status)
        if label == "crash":
            assert "SIGSEGV" in message
        if label == "hang":
            assert "time limit of 8 s" in message
        if label == "raise":
            assert message == "RuntimeError: deliberately broken planner" and "Traceback" in detail
    assert by_planner == {"dijkstra": {"done"}, "crash": {"crashed"}, "hang": {"time_limit"}, "raise": {"error"}}
    success = dict(_rows(db, "SELECT planner, value FROM aggregates WHERE metric = 'success_rate' AND family = 'all'"))
    assert success == {"dijkstra": 1.0, "crash": 0.0, "hang": 0.0, "raise": 0.0}  # failures count as queries
    time.sleep(0.5)
    for *_, pid in runs:
        assert not _alive(pid), f"worker {pid} outlived the run"

    planners.register("raise", "planners.dijkstra:DijkstraPlanner", replace=True)  # the planner was "fixed"
    _run("--suite", SUITE, "--maps", "1", "--planners", "dijkstra,raise", "--workers", "2", "--task-timeout", "8",
         "--retry-failed", "--out", str(out))  # fmt: skip
    statuses = dict(_rows(db, "SELECT p.label, GROUP_CONCAT(DISTINCT r.status) FROM runs r JOIN planners p ON p.id = r.planner_id GROUP BY p.label"))
    assert statuses == {"dijkstra": "done", "crash": "crashed", "hang": "time_limit", "raise": "done"}


def test_workers_share_out_the_cpus(tmp_path: Path) -> None:
    _register("threads", "ThreadsPlanner")
    out = tmp_path / "threads"
    _run("--suite", SUITE, "--maps", "1", "--planners", "threads", "--workers", "2", "--out", str(out))
    expected = os.environ.get("OMP_NUM_THREADS", str(max(1, usable_cpus() // 2)))
    assert {m for (m,) in _rows(out / "results.sqlite", "SELECT message FROM results")} == {f"OMP_NUM_THREADS={expected}"}


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


SLOW_RUN = ("--suite", SUITE, "--maps", "3", "--planners", "slow:delay=0.3,astar", "--workers", "1")
SLOW_TASKS = 3 * 2 * 2


def _cli_process(out: Path) -> list[str]:
    code = "import planners; planners.register('slow', 'harness_planners:SlowPlanner'); from compare.cli.main import main; main()"
    return [sys.executable, "-c", code, "run", *SLOW_RUN, "--out", str(out)]


def _comparable(db: Path) -> tuple[list, list, list]:
    """Everything a run stores that must not depend on timing: per-query metrics, tasks, quality aggregates."""
    results = _rows(
        db, "SELECT p.label, r.k, r.map_index, r.goal_index, x.rover_index, x.status, x.success, x.cost, x.ratio, x.optimal,"
        " x.collisions, x.length_cells, x.smoothness, x.clearance, x.expansions FROM results x JOIN runs r ON r.id = x.run_id"
        " JOIN planners p ON p.id = r.planner_id ORDER BY 1, 2, 3, 4, 5",
    )  # fmt: skip
    runs = _rows(db, "SELECT p.label, r.k, r.map_index, r.goal_index, r.status, r.seed, r.expansions FROM runs r"
                     " JOIN planners p ON p.id = r.planner_id ORDER BY 1, 2, 3, 4")  # fmt: skip
    quality = _rows(db, "SELECT planner, k, family, metric, value, ci_low, ci_high FROM aggregates WHERE metric IN"
                        " ('success_rate', 'optimal_rate', 'score', 'ratio_median') ORDER BY 1, 2, 3, 4")  # fmt: skip
    return results, runs, quality


def _wait_for_tasks(db: Path, count: int, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if db.exists() and _rows(db, "SELECT COUNT(*) FROM sqlite_master WHERE name = 'runs'")[0][0]:
            if _rows(db, "SELECT COUNT(*) FROM runs")[0][0] >= count:
                return
        time.sleep(0.05)
    raise AssertionError(f"{db} never held {count} tasks")


def test_interrupted_and_killed_runs_resume_and_same_seed_gives_identical_metrics(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "interrupted"
    db = out / "results.sqlite"

    # Ctrl-C reaches Python only where SIGINT is not ignored at start-up, and a shell without job control (CI run
    # in the background) starts its children with it ignored: give the CLI the default disposition, as a terminal does.
    ctrl_c = subprocess.Popen(_cli_process(out), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    _wait_for_tasks(db, 2)
    ctrl_c.send_signal(signal.SIGINT)
    assert ctrl_c.wait(timeout=60) == 130
    said = ctrl_c.stderr.read()
    assert "run the same command again to resume" in said
    assert "Traceback" not in said and "leaked semaphore" not in said, said
    after_ctrl_c = _rows(db, "SELECT id, finished_at FROM runs ORDER BY id")

    killed = subprocess.Popen(_cli_process(out), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for_tasks(db, len(after_ctrl_c) + 2)
    os.kill(killed.pid, signal.SIGKILL)
    killed.wait(timeout=30)
    orphans_said = killed.stderr.read()  # the workers hold the pipe too: this returns once they are gone
    assert "Traceback" not in orphans_said and "leaked semaphore" not in orphans_said, orphans_said
    before = _rows(db, "SELECT id, finished_at FROM runs ORDER BY id")
    assert len(after_ctrl_c) < len(before) < SLOW_TASKS, "the runs were not interrupted mid-way"
    assert before[: len(after_ctrl_c)] == after_ctrl_c
    workers = {pid for (pid,) in _rows(db, "SELECT DISTINCT worker_pid FROM runs")}
    time.sleep(1.0)
    assert not any(_alive(pid) for pid in workers), "a worker outlived its run"

    resumed = subprocess.run(_cli_process(out), env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(before)} of {SLOW_TASKS} tasks already done" in resumed.stderr
    assert _rows(db, "SELECT id, finished_at FROM runs WHERE id <= ? ORDER BY id", before[-1][0]) == before  # kept, not redone
    assert _rows(db, "SELECT outcome FROM invocations ORDER BY id") == [("interrupted",), ("running",), ("finished",)]

    _register("slow", "SlowPlanner")
    fresh = tmp_path / "fresh"
    _run(*SLOW_RUN, "--out", str(fresh))
    assert _comparable(db) == _comparable(fresh / "results.sqlite")
    other = tmp_path / "other-seed"
    _run(*SLOW_RUN, "--seed", "1", "--out", str(other))
    assert _comparable(other / "results.sqlite")[0] != _comparable(db)[0]  # the comparison above is not vacuous


def test_perceived_map_is_planned_on_but_paths_are_scored_on_the_truth(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def blind(image: np.ndarray, cell_px: int, **limits: float) -> terrain.Terrain:  # sees no obstacle at all
        return terrain.Terrain(np.ones((image.shape[1] // cell_px, image.shape[2] // cell_px)), image, cell_px)

    monkeypatch.setattr(terrain, "perceive", blind)
    out = tmp_path / "perceived"
    said = _run("--suite", SUITE, "--maps", "2", "--planners", "astar", "--map", "perceived", "--workers", "1", "--out", str(out))
    assert "Planned astar on the perceived map" in " ".join(said.output.split())  # the table says which map it saw
    db = out / "results.sqlite"
    rows = _rows(db, "SELECT success, valid, collisions, status FROM results")
    assert {r[3] for r in rows} == {"solved"}  # astar believed every straight line was free...
    assert any(r[2] > 0 for r in rows) and all(r[0] == r[1] == (r[2] == 0) for r in rows)  # ...the truth disagrees
    assert _rows(db, "SELECT map_mode FROM experiment")[0][0] == "perceived"
    data = _rows(db, "SELECT dtype, shape_json, data FROM map_arrays WHERE map_index = 0 AND name = 'perceived_cost'")[0]
    assert (np.frombuffer(data[2], dtype=data[0]) == 1.0).all()


def test_a_perceived_map_that_blocks_the_goal_fails_the_rovers_not_the_task(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def walls_only(image: np.ndarray, cell_px: int, **limits: float) -> terrain.Terrain:  # every cell but row 0 blocked
        cost = np.full((image.shape[1] // cell_px, image.shape[2] // cell_px), np.inf)
        cost[0] = 1.0
        return terrain.Terrain(cost, image, cell_px)

    monkeypatch.setattr(terrain, "perceive", walls_only)
    out = tmp_path / "blocked"
    _run("--suite", SUITE, "--maps", "2", "--planners", "astar", "--map", "perceived", "--workers", "1", "--out", str(out))
    db = out / "results.sqlite"
    goals = _rows(db, "SELECT goal_row FROM queries")
    assert any(row[0] != 0 for row in goals)  # some goals lie where the perceived map is blocked...
    statuses = {row[0] for row in _rows(db, "SELECT status FROM results")}
    assert statuses and "error" not in statuses  # ...and their tasks still ran, with the goal marked free
    # starts off row 0 are free on the true map but blocked on the perceived one: a failure to plan, not a bad query
    blocked = _rows(db, "SELECT r.status, r.message FROM results r JOIN runs ON r.run_id = runs.id JOIN queries q"
                        " ON (q.map_index, q.goal_index, q.rover_index) = (runs.map_index, runs.goal_index, r.rover_index)"
                        " WHERE q.start_row != 0")  # fmt: skip
    assert blocked and all(status == "no_plan" and "perceived map blocks this start" in message for status, message in blocked)
    stored = _rows(db, "SELECT dtype, data FROM map_arrays WHERE map_index = 0 AND name = 'perceived_cost'")[0]
    assert np.isinf(np.frombuffer(stored[1], dtype=stored[0])).sum() > 0  # the stored estimate is the perceived one

    # a store from before this rule ended those tasks in an error: it is refused, not resumed into this one
    key = json.loads(_rows(db, "SELECT key_json FROM experiment")[0][0])
    del key["perceived_goal"]
    with sqlite3.connect(db) as connection:
        connection.execute("UPDATE experiment SET key_json = ?", (json.dumps(key, sort_keys=True),))
    again = CliRunner().invoke(cli, ["run", "--suite", SUITE, "--maps", "2", "--planners", "astar", "--map", "perceived",
                                     "--workers", "1", "--out", str(out)])  # fmt: skip
    assert again.exit_code == 2 and 'perceived_goal null there, "free" now' in again.output


def test_perception_uses_the_slope_limit_the_map_was_made_with(monkeypatch: pytest.MonkeyPatch) -> None:
    from compare.execution.runner import perceived_terrain

    seen: dict = {}

    def recording(image: np.ndarray, cell_px: int, **limits: float) -> terrain.Terrain:
        seen.update(limits)
        return terrain.Terrain(np.ones((image.shape[1] // cell_px, image.shape[2] // cell_px)), image, cell_px)

    monkeypatch.setattr(terrain, "perceive", recording)
    perceived_terrain(terrain.make("mars-synth-v1", size=64, max_slope_deg=10.0, seed=0))
    assert seen == {"max_slope_deg": 10.0}
    seen.clear()
    perceived_terrain(terrain.make("grid-random-v1", size=8, seed=0))  # a grid map has no slope limit
    assert seen == {}


@pytest.mark.parametrize("count", [0, 1, 249, 250, 251, 777])
def test_bulk_insert_stores_every_row_in_order(tmp_path, count):
    """The store's multi-row INSERTs split rows into statements; none may be lost, repeated or reordered."""
    from compare.results.store import _insert_rows

    db = sqlite3.connect(tmp_path / "rows.sqlite")
    db.execute("CREATE TABLE t (i INTEGER, x REAL, s TEXT)")
    rows = [(i, i / 3 if i % 5 else None, f"r{i}") for i in range(count)]
    _insert_rows(db, "t", 3, iter(rows))
    assert db.execute("SELECT i, x, s FROM t ORDER BY rowid").fetchall() == rows


def test_every_planner_gets_the_stated_thread_budget_and_torch_obeys_it(tmp_path: Path) -> None:
    _register("torch_threads", "TorchThreadsPlanner")
    for threads in (1, 2):
        out = tmp_path / f"threads{threads}"
        _run("--suite", SUITE, "--maps", "1", "--rovers", "2", "--planners", "torch_threads", "--workers", "1",
             "--threads", str(threads), "--out", str(out))  # fmt: skip
        db = out / "results.sqlite"
        assert {m for (m,) in _rows(db, "SELECT message FROM results")} == {f"torch threads {threads}"}
        assert _rows(db, "SELECT workers, threads FROM invocations") == [(1, threads)]


def test_tasks_that_waited_for_a_cpu_are_measured_and_flagged(tmp_path: Path) -> None:
    _register("idle", "IdlePlanner")
    out = tmp_path / "idle"
    result = _run("--suite", SUITE, "--maps", "2", "--rovers", "3", "--planners", "dijkstra,idle", "--out", str(out))
    rows = _rows(out / "results.sqlite", "SELECT p.label, r.call_s, r.cpu_s, r.setup_s, r.planning_s FROM runs r"
                                         " JOIN planners p ON p.id = r.planner_id")  # fmt: skip
    assert {row[0] for row in rows} == {"dijkstra", "idle"}
    for label, call, cpu, setup, planning in rows:
        assert call >= setup + planning > 0 and 0 <= cpu <= call + 0.01  # one thread cannot use more CPU than wall time
        if label == "idle":
            assert call >= 0.2 and cpu < call / CONTENTION_FACTOR
    assert "idle K=3: 100 % of its tasks took over 2 x their CPU time" in result.output
    assert CliRunner().invoke(cli, ["report", str(out)]).exit_code == 0
    markdown = (out / "report.md").read_text()
    assert "| waited for CPU % |" in markdown and "thread budget per worker: 1 thread." in markdown
    idle_row = next(line for line in markdown.splitlines() if line.startswith("| idle | 3 |") and "ms" not in line[:12])
    assert "| 100.0" in idle_row, idle_row


def test_workers_import_the_installed_package_whatever_the_working_directory(tmp_path: Path) -> None:
    """A ``planners.py`` or ``compare/`` in the directory a user runs from must not replace the package in the workers."""
    (tmp_path / "planners.py").write_text("notes = 'a stray planners.py that imports cleanly'\n")
    (tmp_path / "compare").mkdir()
    (tmp_path / "compare" / "__init__.py").write_text("raise SystemExit(3)\n")
    command = [str(Path(sys.executable).with_name("compare")), "run", "--planners", "astar", "--suite", "grid16-v1",
               "--maps", "1", "--rovers", "2", "--workers", "1", "--out", str(tmp_path / "out")]  # fmt: skip
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert _rows(tmp_path / "out" / "results.sqlite", "SELECT DISTINCT status FROM runs") == [("done",)], result.stderr


def _send_environment(connection) -> None:
    connection.send({name: os.environ.get(name) for name in ("PYTHONSAFEPATH", "ROVERBENCH_SAFE_PATH_ADDED")})


def test_the_fork_servers_start_up_settings_reach_neither_the_caller_nor_the_workers(monkeypatch) -> None:
    from multiprocessing import forkserver

    from compare.execution.executor import _context, _start_fork_server

    monkeypatch.delenv("PYTHONSAFEPATH", raising=False)
    context = _context()
    server = forkserver._forkserver
    _start_fork_server(server)
    os.kill(server._forkserver_pid, signal.SIGKILL)  # so the next start really starts one, with the settings
    time.sleep(0.2)
    before = signal.getsignal(signal.SIGINT)
    _start_fork_server(server)
    assert "PYTHONSAFEPATH" not in os.environ and signal.getsignal(signal.SIGINT) is before
    ours, theirs = context.Pipe()
    worker = context.Process(target=_send_environment, args=(theirs,))
    worker.start()
    assert ours.recv() == {"PYTHONSAFEPATH": None, "ROVERBENCH_SAFE_PATH_ADDED": None}
    worker.join(timeout=30)
