"""Results files of an older schema read back unchanged, and are migrated only when a run writes to them."""

from __future__ import annotations

import csv
import shutil
import sqlite3
from contextlib import closing
from pathlib import Path

import pytest
from cli_checks import fails_with_one_line
from click.testing import CliRunner

from compare.cli.main import cli
from compare.results.store import SCHEMA_VERSION, Store

RUN = ["run", "--suite", "grid16-v1", "--maps", "1", "--rovers", "2", "--workers", "1"]


def _older_schema(directory: Path, version: int) -> None:
    """Turn a results file into what an older schema wrote: schema 2 had no CPU times and no thread counts,
    schema 1 not even runs.prefix_s and scenario_queries."""
    with closing(sqlite3.connect(directory / "results.sqlite")) as db:
        for table, column in (("runs", "call_s"), ("runs", "cpu_s"), ("invocations", "threads")):
            db.execute(f"ALTER TABLE {table} DROP COLUMN {column}")  # noqa: S608 (fixed names)
        if version == 1:
            db.execute("ALTER TABLE runs DROP COLUMN prefix_s")
            db.execute("DROP TABLE scenario_queries")
        db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(version),))
        db.commit()


def _schema_1(directory: Path) -> None:
    _older_schema(directory, 1)


def _export(directory: Path, target: Path) -> dict[str, list[dict]]:
    result = CliRunner().invoke(cli, ["export", str(directory), "--csv", "--to", str(target)])
    assert result.exit_code == 0, result.output
    out = {}
    for name in ("queries", "runs", "aggregates"):
        with (target / f"{name}.csv").open() as handle:
            out[name] = list(csv.DictReader(handle))
    return out


def _columns(db: Path, table: str) -> set[str]:
    with closing(sqlite3.connect(db)) as connection:
        return {row[1] for row in connection.execute(f"PRAGMA table_info({table})")}  # noqa: S608 (fixed names)


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("schema") / "run"
    result = CliRunner().invoke(cli, [*RUN, "--planners", "dijkstra", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_a_schema_1_file_reads_back_as_it_was_written(stored: Path, tmp_path: Path) -> None:
    old = tmp_path / "old"
    shutil.copytree(stored, old)
    _schema_1(old)
    now, then = _export(stored, tmp_path / "now"), _export(old, tmp_path / "then")
    assert then["queries"] == now["queries"]  # no scenario columns to lose: they are empty in both
    # measured since schema 2 (in a schema 1 file the first moves came with the whole path) or 3 (CPU time)
    derived = {"prefix_s", "first20_s", "call_s", "cpu_s"}
    for a, b in zip(then["runs"], now["runs"], strict=True):
        assert {k: v for k, v in a.items() if k not in derived} == {k: v for k, v in b.items() if k not in derived}
        assert a["prefix_s"] == "" and float(a["first20_s"]) == float(a["setup_s"]) + float(a["planning_s"])
    later = {"first20_ms", "cpu_ms", "cpu_share", "contended_rate"}
    same = [(a["metric"], a["value"]) for a in then["aggregates"] if a["metric"] not in later]
    assert same == [(b["metric"], b["value"]) for b in now["aggregates"] if b["metric"] not in later]
    assert {"cpu_ms", "cpu_share", "contended_rate"} & {a["metric"] for a in then["aggregates"]} == set()  # not measured then
    assert CliRunner().invoke(cli, ["report", str(old), "--to", str(tmp_path / "report")]).exit_code == 0
    store = Store.open_existing(old)
    try:
        assert store._schema_version() == 1  # reading never writes
    finally:
        store.close()


@pytest.mark.parametrize("version", [1, 2])
def test_a_run_on_an_older_file_migrates_it_and_keeps_its_rows(stored: Path, tmp_path: Path, version: int) -> None:
    old = tmp_path / "old"
    shutil.copytree(stored, old)
    _older_schema(old, version)
    before = _export(old, tmp_path / "before")
    result = CliRunner().invoke(cli, [*RUN, "--planners", "dijkstra,astar", "--out", str(old)])
    assert result.exit_code == 0, result.output
    db = old / "results.sqlite"
    assert {"prefix_s", "call_s", "cpu_s"} <= _columns(db, "runs") and "scenario_index" in _columns(db, "scenario_queries")
    assert "threads" in _columns(db, "invocations")
    with closing(sqlite3.connect(db)) as connection:
        assert connection.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == (str(SCHEMA_VERSION),)
    after = _export(old, tmp_path / "after")
    assert [q for q in after["queries"] if q["planner"] == "dijkstra"] == before["queries"]
    assert [r for r in after["runs"] if r["planner"] == "dijkstra"] == before["runs"]  # what they lacked stays unmeasured
    with closing(sqlite3.connect(db)) as connection:
        cpu = connection.execute("SELECT p.label, r.cpu_s FROM runs r JOIN planners p ON p.id = r.planner_id").fetchall()
        threads = connection.execute("SELECT threads FROM invocations ORDER BY id").fetchall()
    assert {label for label, seconds in cpu if seconds is None} == {"dijkstra"}  # only the new tasks have CPU times
    assert threads == [(None,), (1,)]
    assert len([r for r in after["runs"] if r["planner"] == "astar"]) == len(before["runs"])


def test_a_newer_schema_is_refused_with_the_versions_read(stored: Path, tmp_path: Path) -> None:
    newer = tmp_path / "newer"
    shutil.copytree(stored, newer)
    with closing(sqlite3.connect(newer / "results.sqlite")) as db:
        db.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
        db.commit()
    fails_with_one_line(["report", str(newer)], "has results schema 99", "reads 1 to 3")
