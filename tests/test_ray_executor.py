"""``--executor ray``: the same stored rows as a local run, the same failure handling, Ctrl-C and resumption, datasets.

Every test that runs work shares one local Ray instance with 2 CPUs (the
session fixture ``ray_cluster``); the command line joins it as a user's
``compare run --executor ray`` joins a cluster.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_checks import fails_with_one_line
from click.testing import CliRunner
from test_harness import _alive, _wait_for_tasks

import planners
from compare.cli.main import cli
from compare.cli.specs import resolve_all
from compare.execution.executor import LocalProcessExecutor
from compare.execution.ray_executor import RayExecutor
from compare.execution.runner import RunConfig, Runner
from compare.suites.registry import get_suite
from learned.datasets import build_dataset, open_dataset, preset
from learned.trainset import dataset_hash

TESTS = Path(__file__).parent
#: Deterministic planners of every kind: exact, incremental, any-angle, learned (on the CPU), sampling with a count budget.
DETERMINISTIC = "dijkstra,astar,dstar_lite,theta_star,dbcnn-coord-ctx,prmstar:iterations=300"
#: Columns that measure how a run went rather than what it found: timings, memory, processes, clocks, row ids.
NOT_RESULTS = {"id", "created_at", "started_at", "finished_at", "setup_s", "planning_s", "prefix_s", "init_s", "worker_s",
               "peak_rss_bytes", "rss_method", "cuda_peak_bytes", "worker_pid", "invocation_id", "call_s", "cpu_s"}  # fmt: skip
SECONDS = re.compile(r"\b\d+(\.\d+)? s\b")
TIMING_METRICS = {"init_s", "peak_rss_mb", "per_rover_ms", "planning_ms", "setup_ms", "total_ms", "query_ms", "first20_ms",
                  "total_time_ratio", "cpu_ms", "cpu_share", "contended_rate"}  # fmt: skip


#: The broken planners registered here must not outlive the test that needs them.
pytestmark = pytest.mark.usefixtures("private_registry")


def _run(*args: str) -> None:
    result = CliRunner().invoke(cli, ["run", *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output


def _stored(db: Path) -> dict[str, list]:
    """Every table's rows without the columns of NOT_RESULTS, runs named by their key instead of their id, sorted."""
    with sqlite3.connect(db) as connection:
        keys = {run_id: key for run_id, *key in connection.execute(
            "SELECT r.id, p.label, r.map_index, r.goal_index, r.k FROM runs r JOIN planners p ON p.id = r.planner_id")}  # fmt: skip
        tables = [name for (name,) in connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        out = {}
        for table in tables:
            cursor = connection.execute(f"SELECT * FROM {table}")
            columns = [c[0] for c in cursor.description]
            rows = []
            for row in cursor:
                record = dict(zip(columns, row))
                if table in ("aggregates", "paired") and record["metric"] in TIMING_METRICS:
                    continue
                if "run_id" in record:
                    record["run_id"] = keys[record["run_id"]]
                if table == "runs":
                    record["planner_id"] = keys[record["id"]]
                if "message" in record:  # a planner may report its time in a rover's message ("0.005 s in OMPL")
                    record["message"] = SECONDS.sub("(time)", record["message"])
                rows.append(tuple(v for c, v in record.items() if c not in NOT_RESULTS))
            out[table] = sorted(rows, key=repr)
    return out


def test_ray_stores_the_rows_of_a_local_run_except_timings(ray_cluster: str, tmp_path: Path) -> None:
    # No wall-time budget: with one, OMPL planners plan for the time they are given and no two runs agree.
    specs = tuple(resolve_all(DETERMINISTIC))
    stores = {}
    for name, executor in (("local", LocalProcessExecutor(2)), ("ray", RayExecutor(2))):
        config = RunConfig(get_suite("grid64-v1"), specs, 1, (1, 4), 0, None, "oracle", 2, tmp_path / name)
        Runner(config, executor).run().store.close()
        stores[name] = _stored(tmp_path / name / "results.sqlite")
    local, ray = stores["local"], stores["ray"]
    assert len(local["runs"]) == 6 * 2 * 2 and {run[4] for run in local["runs"]} == {"done"}  # status: every task planned
    assert len(local["results"]) == 6 * 2 * (1 + 4) and local["paths"] and local["value_maps"]
    assert local == ray


def test_failures_on_ray_are_those_of_a_local_run(ray_cluster: str, tmp_path: Path) -> None:
    for name, cls in (("crash", "CrashPlanner"), ("hang", "HangPlanner"), ("raise", "RaisePlanner"), ("kill_host", "KillHostPlanner")):
        planners.register(name, f"harness_planners:{cls}", replace=True)
    out = tmp_path / "broken"
    # The time limit must outlast Ray's notice of a dead actor (kill_host), which once took over 8 s on a 2-core CI run.
    _run("--suite", "grid16-v1", "--maps", "1", "--rovers", "1", "--planners", "dijkstra,crash,hang,raise,kill_host",
         "--executor", "ray", "--workers", "2", "--task-timeout", "20", "--out", str(out))  # fmt: skip
    with sqlite3.connect(out / "results.sqlite") as db:
        runs = db.execute("SELECT p.label, r.status, r.message, r.detail, r.worker_pid FROM runs r"
                          " JOIN planners p ON p.id = r.planner_id").fetchall()  # fmt: skip
    statuses: dict[str, set] = {}
    for label, status, message, detail, _ in runs:
        statuses.setdefault(label, set()).add(status)
        if label == "crash":
            assert message == "the worker process was killed by SIGSEGV"
        if label == "hang":
            assert message == "no answer within the task time limit of 20 s; the worker was killed"
        if label == "raise":
            assert message == "RuntimeError: deliberately broken planner" and "Traceback" in detail
        if label == "kill_host":
            assert message.startswith("the Ray worker was lost: The actor is dead") and "actor_id" in detail
    assert statuses == {"dijkstra": {"done"}, "crash": {"crashed"}, "hang": {"time_limit"}, "raise": {"error"}, "kill_host": {"crashed"}}
    worker_pids = {pid for *_, pid in runs if pid}
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in worker_pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(pid) for pid in worker_pids), "a worker process outlived the run"


def test_ctrl_c_stops_the_cluster_and_the_same_command_resumes(ray_cluster: str, tmp_path: Path) -> None:
    out = tmp_path / "interrupted"
    db = out / "results.sqlite"
    # 12 tasks, 6 of them 1 s long on 2 workers: seconds of work are left when the Ctrl-C comes, even on a loaded machine
    args = ["run", "--suite", "grid16-v1", "--maps", "3", "--rovers", "1", "--planners", "slow:delay=1.0,astar", "--workers", "2",
            "--executor", "ray", "--ray-address", ray_cluster, "--out", str(out)]  # fmt: skip
    code = "import planners; planners.register('slow', 'harness_planners:SlowPlanner'); from compare.cli.main import main; main()"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    driver = subprocess.Popen([sys.executable, "-c", code, *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    _wait_for_tasks(db, 2)
    driver.send_signal(signal.SIGINT)
    assert driver.wait(timeout=60) == 130
    assert "run the same command again to resume" in driver.stderr.read()
    with sqlite3.connect(db) as connection:
        before = connection.execute("SELECT id, finished_at FROM runs ORDER BY id").fetchall()
        pids = {pid for (pid,) in connection.execute("SELECT DISTINCT worker_pid FROM runs")}
    assert 2 <= len(before) < 3 * 2 * 2, "the run was not interrupted mid-way"
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(pid) for pid in pids), "the cluster kept working after Ctrl-C"

    planners.register("slow", "harness_planners:SlowPlanner")
    _run(*args[1:])
    with sqlite3.connect(db) as connection:
        assert connection.execute("SELECT id, finished_at FROM runs WHERE id <= ? ORDER BY id", (before[-1][0],)).fetchall() == before
        assert connection.execute("SELECT COUNT(*) FROM runs WHERE status = 'done'").fetchone()[0] == 3 * 2 * 2
        assert connection.execute("SELECT outcome FROM invocations ORDER BY id").fetchall() == [("interrupted",), ("finished",)]


def test_without_ray_installed_the_option_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    fails_with_one_line(["run", "--executor", "ray", "--out", str(tmp_path / "run")], "--executor ray needs Ray", "pip install '.[ray]'")
    fails_with_one_line(["dataset", "build", "--preset", "tiny-grid16", "--executor", "ray", "--out", str(tmp_path / "data")], "pip install")
    assert not (tmp_path / "run").exists() and not (tmp_path / "data").exists()


def test_an_unreachable_cluster_or_a_stray_address_is_one_line(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import ray

    monkeypatch.setattr(ray, "is_initialized", lambda: False)  # as in a fresh process, whatever the session started
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        closed = f"127.0.0.1:{probe.getsockname()[1]}"  # nothing listens there once the socket is closed
    fails_with_one_line(["run", "--executor", "ray", "--ray-address", closed, "--out", str(tmp_path / "a")], f"--ray-address {closed}", "cannot reach")
    fails_with_one_line(["run", "--ray-address", "auto", "--out", str(tmp_path / "b")], "--ray-address needs --executor ray")
    ipv6 = fails_with_one_line(["run", "--executor", "ray", "--ray-address", f"[::1]:{closed.rsplit(':')[1]}", "--out", str(tmp_path / "f")],
                               "cannot reach")  # fmt: skip
    assert "Name or service not known" not in ipv6  # the brackets are not part of the host
    with monkeypatch.context() as environment:  # Ray's own variable names the cluster: joined, not sized with num_cpus
        environment.setenv("RAY_ADDRESS", closed)
        fails_with_one_line(["run", "--executor", "ray", "--workers", "1", "--out", str(tmp_path / "g")], f"RAY_ADDRESS={closed}", "cannot reach")
    def client_missing(**options):
        raise ValueError("Ray Client requires pip package `ray[client]`. If you installed the minimal Ray ...\nmore")

    with monkeypatch.context() as without_client:  # what ray.init raises for ray:// without the ray[client] extra
        without_client.setattr(ray, "init", client_missing)
        fails_with_one_line(["run", "--executor", "ray", "--ray-address", "ray://127.0.0.1:1", "--out", str(tmp_path / "h")],
                            "--ray-address ray://127.0.0.1:1: Ray Client requires")  # fmt: skip
    fails_with_one_line(["run", "--executor", "nonsense", "--out", str(tmp_path / "c")], "'--executor'", "'local', 'ray'")
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # so that the Ray check, not the missing GPU, speaks
    fails_with_one_line(["run", "--executor", "ray", "--planners", "dbcnn:device=cuda", "--out", str(tmp_path / "e")], "use --executor local for CUDA")
    fails_with_one_line(["dataset", "build", "--preset", "tiny-grid16", "--executor", "ray", "--ray-address", closed, "--out", str(tmp_path / "d")],
           "cannot reach")  # fmt: skip
    assert not any(tmp_path.iterdir())


def test_a_cluster_named_by_ray_address_lends_all_its_cpus_as_without_the_variable_a_flag_does(
    ray_cluster: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from compare.execution.ray_cluster import cluster_cpus
    from compare.execution.selection import open_executor

    monkeypatch.setattr("compare.execution.runner.default_harness_workers", lambda: 1)  # fewer than the cluster's 2
    for environment, flag in ((ray_cluster, None), (None, ray_cluster)):
        if environment is None:
            monkeypatch.delenv("RAY_ADDRESS", raising=False)
        else:
            monkeypatch.setenv("RAY_ADDRESS", environment)
        with open_executor("ray", None, flag) as pool:
            assert pool.workers == cluster_cpus() == 2
    monkeypatch.setenv("RAY_ADDRESS", "local")  # Ray's word for "start your own": the harness's half of the CPUs here
    with open_executor("ray", None, None) as pool:
        assert pool.workers == 1


def test_datasets_built_on_ray_have_the_local_content_hash_and_the_reproduction_runs_on_ray(
        ray_cluster: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    from compare import reproduce

    tiny = reproduce.SCALES["tiny"]
    config = preset(tiny.grid_preset, maps=tiny.grid_maps, seed=tiny.seed)
    local = build_dataset(config, tmp_path / "local", workers=1)
    result = CliRunner().invoke(cli, ["dataset", "build", "--preset", tiny.grid_preset, "--maps", str(tiny.grid_maps), "--executor",
                                      "ray", "--workers", "2", "--no-progress", "--out", str(tmp_path / "cli")])  # fmt: skip
    assert result.exit_code == 0, result.output
    data = tmp_path / "datasets" / "grid"
    reproduce.build_dataset_step(tiny, "grid", data, 2, False, "ray")
    for built in (open_dataset(tmp_path / "cli"), open_dataset(data)):
        built.verify()
        assert dataset_hash(built) == dataset_hash(local) and built.manifest["workers"] == 2 != local.manifest["workers"]

    monkeypatch.setattr(reproduce, "MODELS", ())  # the classical planners only: no networks to train here
    summary = reproduce.harness_step(data, tmp_path / "runs", "oracle", "cpu", 2, tmp_path / "harness" / "summary.json", "ray")
    assert reproduce.json.loads(summary.read_text())["planners"].keys() == {"astar", "dijkstra"}
    with sqlite3.connect(tmp_path / "harness" / "results.sqlite") as db:
        assert db.execute("SELECT DISTINCT status FROM runs").fetchall() == [("done",)]
        assert db.execute("SELECT workers FROM invocations").fetchall() == [(2,)]


def test_reproduce_paper_passes_the_executor_options_on(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from compare import reproduce

    seen = {}
    monkeypatch.setattr(reproduce, "reproduce", lambda *args, **kwargs: seen.update(kwargs) or reproduce.Outcome(tmp_path, (), ()))
    result = CliRunner().invoke(cli, ["reproduce", "paper", "--scale", "tiny", "--out", str(tmp_path), "--executor", "ray",
                                      "--ray-address", "auto"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (seen["executor"], seen["ray_address"]) == ("ray", "auto")
