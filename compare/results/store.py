"""The results store: one SQLite file per experiment, written as work completes.

Every finished task is committed in one transaction (its run row, one row
per rover, sample paths, a value map), in WAL mode, so an interrupted run
(Ctrl-C, a crash, a killed process) loses at most the tasks in flight, and
re-running the same command skips every task already stored.  A run locks its
directory (``results.lock``) so that a second run on it stops at once; report
and export only read, through a read-only connection.  The tables are
documented in docs/results-schema.md; arrays are stored as raw little-endian
bytes next to their dtype and shape, so nothing needs pickle to read back.

Schema versions only ever add: version 2 added ``runs.prefix_s`` and the
table ``scenario_queries``; version 3 added ``runs.call_s``, ``runs.cpu_s``
(the wall and CPU time of the timed call) and ``invocations.threads``.  A file of an older version is read as it is (what
it lacks reads as NULL or no rows, so its results read back unchanged) and is
brought up to date, in one transaction, only when a run opens it to write.
"""

from __future__ import annotations

import fcntl
import json
import os
import sqlite3
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cache
from itertools import chain, repeat
from pathlib import Path

import numpy as np

from compare.execution.tasks import TaskKey, TaskResult
from compare.results.metrics import ScoredRovers
from compare.suites.queries import GoalQueries, StatedProblems
from planners import PlannerSpec

FORMAT = "roverbench-results"
SCHEMA_VERSION = 3
#: Versions this code reads; older ones are migrated when a run writes to them (see the module docstring).
READABLE_VERSIONS = (1, 2, 3)
DB_NAME = "results.sqlite"
#: Held (flock) by the run that has the directory open; the kernel drops it when that process dies.
LOCK_NAME = "results.lock"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL) STRICT;
CREATE TABLE IF NOT EXISTS experiment (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    created_at TEXT NOT NULL, command TEXT NOT NULL, suite_id TEXT NOT NULL, suite_json TEXT NOT NULL,
    seed INTEGER NOT NULL, maps INTEGER NOT NULL, rovers_json TEXT NOT NULL, budget_s REAL,
    map_mode TEXT NOT NULL, key_json TEXT NOT NULL, versions_json TEXT NOT NULL, host_json TEXT NOT NULL) STRICT;
CREATE TABLE IF NOT EXISTS invocations (
    id INTEGER PRIMARY KEY, command TEXT NOT NULL, started_at TEXT NOT NULL, finished_at TEXT,
    outcome TEXT NOT NULL, workers INTEGER NOT NULL, tasks_run INTEGER NOT NULL DEFAULT 0,
    versions_json TEXT NOT NULL, host_json TEXT NOT NULL, threads INTEGER) STRICT;
CREATE TABLE IF NOT EXISTS planners (
    id INTEGER PRIMARY KEY, label TEXT NOT NULL UNIQUE, name TEXT NOT NULL, params_json TEXT NOT NULL,
    target TEXT NOT NULL, tags TEXT NOT NULL, description TEXT NOT NULL, position INTEGER NOT NULL) STRICT;
CREATE TABLE IF NOT EXISTS maps (
    map_index INTEGER PRIMARY KEY, family TEXT NOT NULL, spec_json TEXT NOT NULL, rows INTEGER NOT NULL,
    cols INTEGER NOT NULL, cell_px INTEGER NOT NULL, meters_per_cell REAL, obstacle_fraction REAL NOT NULL,
    checksum TEXT NOT NULL) STRICT;
CREATE TABLE IF NOT EXISTS map_arrays (
    map_index INTEGER NOT NULL, name TEXT NOT NULL, dtype TEXT NOT NULL, shape_json TEXT NOT NULL, data BLOB NOT NULL,
    PRIMARY KEY (map_index, name)) STRICT;
CREATE TABLE IF NOT EXISTS queries (
    map_index INTEGER NOT NULL, goal_index INTEGER NOT NULL, rover_index INTEGER NOT NULL,
    goal_row INTEGER NOT NULL, goal_col INTEGER NOT NULL, start_row INTEGER NOT NULL, start_col INTEGER NOT NULL,
    band INTEGER NOT NULL, optimum REAL NOT NULL, PRIMARY KEY (map_index, goal_index, rover_index)) STRICT;
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY, planner_id INTEGER NOT NULL REFERENCES planners(id), map_index INTEGER NOT NULL,
    goal_index INTEGER NOT NULL, k INTEGER NOT NULL, status TEXT NOT NULL, message TEXT NOT NULL, detail TEXT NOT NULL,
    seed INTEGER NOT NULL, setup_s REAL, planning_s REAL, init_s REAL NOT NULL, setup_expansions INTEGER,
    expansions INTEGER, samples INTEGER, peak_rss_bytes INTEGER, rss_method TEXT NOT NULL, cuda_peak_bytes INTEGER,
    device TEXT, worker_pid INTEGER NOT NULL, worker_s REAL NOT NULL, invocation_id INTEGER NOT NULL,
    finished_at TEXT NOT NULL, prefix_s REAL, call_s REAL, cpu_s REAL, UNIQUE (planner_id, map_index, goal_index, k)) STRICT;
CREATE TABLE IF NOT EXISTS results (
    run_id INTEGER NOT NULL REFERENCES runs(id), rover_index INTEGER NOT NULL, status TEXT NOT NULL,
    success INTEGER NOT NULL, valid INTEGER NOT NULL, cost REAL, ratio REAL, optimal INTEGER NOT NULL,
    collisions INTEGER NOT NULL, length_cells REAL, length_m REAL, smoothness REAL, clearance REAL,
    expansions INTEGER NOT NULL, samples INTEGER NOT NULL, message TEXT NOT NULL, PRIMARY KEY (run_id, rover_index)) STRICT;
CREATE TABLE IF NOT EXISTS paths (
    run_id INTEGER NOT NULL REFERENCES runs(id), rover_index INTEGER NOT NULL, kind TEXT NOT NULL,
    points_json TEXT NOT NULL, PRIMARY KEY (run_id, rover_index)) STRICT;
CREATE TABLE IF NOT EXISTS value_maps (
    run_id INTEGER PRIMARY KEY REFERENCES runs(id), dtype TEXT NOT NULL, shape_json TEXT NOT NULL, data BLOB NOT NULL) STRICT;
CREATE TABLE IF NOT EXISTS aggregates (
    planner TEXT NOT NULL, k INTEGER NOT NULL, family TEXT NOT NULL, metric TEXT NOT NULL, value REAL,
    ci_low REAL, ci_high REAL, n INTEGER NOT NULL, PRIMARY KEY (planner, k, family, metric)) STRICT;
CREATE TABLE IF NOT EXISTS paired (
    planner TEXT NOT NULL, baseline TEXT NOT NULL, k INTEGER NOT NULL, family TEXT NOT NULL, metric TEXT NOT NULL,
    value REAL, ci_low REAL, ci_high REAL, n INTEGER NOT NULL, PRIMARY KEY (planner, baseline, k, family, metric)) STRICT;
"""
#: Added in schema 2 (with ``runs.prefix_s``): the problem-file identity of queries read from one (a MovingAI scenario).
_SCENARIO_TABLE = """
CREATE TABLE IF NOT EXISTS scenario_queries (
    map_index INTEGER NOT NULL, goal_index INTEGER NOT NULL, rover_index INTEGER NOT NULL, scenario_index INTEGER NOT NULL,
    scenario_optimum REAL NOT NULL, data_error INTEGER NOT NULL, PRIMARY KEY (map_index, goal_index, rover_index)) STRICT;
"""
_SCHEMA += _SCENARIO_TABLE
if sqlite3.sqlite_version_info < (3, 37):  # STRICT tables are newer; older SQLite gets the same tables, checked on reading
    _SCHEMA = _SCHEMA.replace(" STRICT;", ";")
    _SCENARIO_TABLE = _SCENARIO_TABLE.replace(" STRICT;", ";")


_ROWS_PER_INSERT = 250


def _insert_rows(db: sqlite3.Connection, table: str, width: int, rows: Iterable[tuple]) -> None:
    """Insert rows with multi-row INSERTs: about 30 % less time per row than ``executemany`` (docs/performance.md)."""
    flat = list(chain.from_iterable(rows))
    count = len(flat) // width
    for first in range(0, count, _ROWS_PER_INSERT):
        n = min(_ROWS_PER_INSERT, count - first)
        db.execute(_insert_statement(table, width, n), flat[first * width : (first + n) * width])


@cache
def _insert_statement(table: str, width: int, rows: int) -> str:
    row = "(" + ", ".join("?" * width) + ")"
    return f"INSERT INTO {table} VALUES " + ", ".join([row] * rows)  # noqa: S608 (fixed table names)


class StoreError(ValueError):
    """The results file cannot be used for this command (another experiment, another format)."""


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def encode_array(array: np.ndarray) -> tuple[str, str, bytes]:
    """(dtype, shape JSON, little-endian bytes) of an array."""
    little = np.ascontiguousarray(array).astype(np.asarray(array).dtype.newbyteorder("<"), copy=False)
    return little.dtype.str, json.dumps(list(little.shape)), little.tobytes()


def decode_array(dtype: str, shape_json: str, data: bytes) -> np.ndarray:
    return np.frombuffer(data, dtype=np.dtype(dtype)).reshape(json.loads(shape_json)).copy()


@dataclass(frozen=True)
class Experiment:
    """The experiment row, decoded."""

    command: str
    suite_id: str
    suite: dict
    seed: int
    maps: int
    rovers: list[int]
    budget_s: float | None
    map_mode: str
    created_at: str
    versions: dict
    host: dict
    budget_count: int | None = None  # from the experiment key (set only by --budget-count)


def _lock(directory: Path) -> int:
    """Lock ``directory`` for this process (an advisory flock on its lock file); returns the lock's descriptor.

    A second run on the directory is refused with the first one's pid.  The
    lock dies with its process (even under SIGKILL), so it never goes stale.
    """
    path = directory / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as error:
        raise StoreError(f"cannot write to the results directory {directory} ({error.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise StoreError(
            f"{directory} is in use by another compare run (pid {holder}); wait for it to finish or pass another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def _read_only_connection(path: Path) -> sqlite3.Connection:
    """A connection that cannot write: ``mode=ro``, or also ``immutable=1`` where a reader cannot even
    create the WAL index (a read-only directory or medium, where no writer can be at work either)."""
    uri = path.resolve().as_uri()
    connection = sqlite3.connect(f"{uri}?mode=ro", uri=True, isolation_level=None)
    try:
        connection.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
    except sqlite3.OperationalError:
        connection.close()
        connection = sqlite3.connect(f"{uri}?mode=ro&immutable=1", uri=True, isolation_level=None)
    except sqlite3.DatabaseError:
        connection.close()
        raise
    return connection


class Store:
    """One experiment's SQLite file."""

    def __init__(self, path: Path, connection: sqlite3.Connection, lock: int | None = None) -> None:
        self.path = path
        self.db = connection
        self._lock = lock

    # -- opening -------------------------------------------------------------------------
    @classmethod
    def _connect(cls, path: Path, read_only: bool = False) -> sqlite3.Connection:
        if path.is_dir():
            raise StoreError(f"{path} is a directory, not a results file")
        try:
            if read_only:
                return _read_only_connection(path)
            connection = sqlite3.connect(path, isolation_level=None)
        except sqlite3.OperationalError as error:
            raise StoreError(f"cannot open {path} ({error})") from None
        except sqlite3.DatabaseError as error:
            raise StoreError(f"{path} is not a roverbench results file ({error})") from None
        try:
            connection.execute("PRAGMA journal_mode=WAL")
            connection.execute("PRAGMA synchronous=NORMAL")
            connection.execute("PRAGMA foreign_keys=ON")
        except sqlite3.DatabaseError as error:
            connection.close()
            if isinstance(error, sqlite3.OperationalError):  # unwritable file or directory, not a format problem
                raise StoreError(f"cannot open {path} for writing ({error})") from None
            raise StoreError(f"{path} is not a roverbench results file ({error})") from None
        return connection

    @classmethod
    def create_or_open(cls, directory: Path, key: dict, command: str, versions: dict, host: dict) -> Store:
        """Open the experiment in ``directory``, creating it; another experiment there is an error.

        The directory stays locked until :meth:`close`.  A results file with no
        tables (its creation failed) or whose experiment has no finished task
        yet is created afresh: nothing in it can be lost.
        """
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise StoreError(f"cannot create the results directory {directory} ({error.strerror})") from None
        lock = _lock(directory)
        try:
            store = cls(directory / DB_NAME, cls._connect(directory / DB_NAME), lock)
        except BaseException:
            os.close(lock)
            raise
        try:
            tables = [name for (name,) in store.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
            if tables:
                store._check_format()
                has_tasks = store.db.execute("SELECT EXISTS (SELECT 1 FROM runs)").fetchone()[0]
                if has_tasks or store._stored_key() == json.loads(json.dumps(key)):
                    store._check_key(key)
                    store._check_writable()
                    store._migrate()
                    return store
            store._create(key, command, versions, host, replacing=tables)
        except sqlite3.OperationalError as error:
            store.close()
            raise StoreError(f"cannot write {store.path} ({error})") from None
        except BaseException:
            store.close()
            raise
        return store

    def _create(self, key: dict, command: str, versions: dict, host: dict, replacing: list[str]) -> None:
        """Schema, format and experiment in one transaction (dropping the tables of an experiment with no task)."""
        drops = "".join(f'DROP TABLE "{name}";' for name in replacing)
        self.db.executescript("BEGIN IMMEDIATE;" + drops + _SCHEMA)
        with _Committing(self.db):
            self.db.executemany("INSERT INTO meta VALUES (?, ?)", [("format", FORMAT), ("schema_version", str(SCHEMA_VERSION))])
            self.db.execute(
                "INSERT INTO experiment VALUES (1, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    now(), command, key["suite"]["id"], json.dumps(key["suite"]), key["seed"], key["maps"],
                    json.dumps(key["rovers"]), key["budget_s"], key["map_mode"], json.dumps(key, sort_keys=True),
                    json.dumps(versions), json.dumps(host),
                ),
            )  # fmt: skip

    @classmethod
    def open_existing(cls, directory: Path) -> Store:
        """Open a stored experiment read-only (report, export): it may be archived on a read-only medium."""
        path = directory / DB_NAME if directory.is_dir() else directory
        if not path.exists():
            raise StoreError(f"no results in {directory}: {path.name} not found (run `compare run --out {directory}` first)")
        store = cls(path, cls._connect(path, read_only=True))
        try:
            store._check_format()
        except StoreError:
            store.close()
            raise
        return store

    def _check_format(self) -> None:
        try:
            meta = dict(self.db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as error:
            raise StoreError(f"{self.path} is not a roverbench results file ({error})") from None
        if meta.get("format") != FORMAT:
            raise StoreError(f"{self.path} is not a roverbench results file")
        if int(meta.get("schema_version", -1)) not in READABLE_VERSIONS:
            readable = " to ".join(map(str, (READABLE_VERSIONS[0], READABLE_VERSIONS[-1])))
            raise StoreError(f"{self.path} has results schema {meta.get('schema_version')}; this roverbench reads {readable}")

    def _migrate(self) -> None:
        """Bring a file of an older schema up to date (a run is about to write to it); one transaction, nothing rewritten."""
        version = self._schema_version()
        if version == SCHEMA_VERSION:
            return
        with self.transaction():
            if version < 2:
                self.db.execute("ALTER TABLE runs ADD COLUMN prefix_s REAL")
                self.db.execute(_SCENARIO_TABLE)
            for table, column in (("runs", "call_s REAL"), ("runs", "cpu_s REAL"), ("invocations", "threads INTEGER")):
                self.db.execute(f"ALTER TABLE {table} ADD COLUMN {column}")  # noqa: S608 (fixed names)
            self.db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))

    def _schema_version(self) -> int:
        return int(self.db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0])

    def has_table(self, name: str) -> bool:
        found = self.db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (name,)).fetchone()
        return found is not None

    def column_or_null(self, table: str, column: str, alias: str) -> str:
        """The SQL of a column added in a later schema: ``alias.column``, or NULL in an older file, which did not measure it."""
        columns = {row[1] for row in self.db.execute(f"PRAGMA table_info({table})")}  # noqa: S608 (fixed names)
        return f"{alias}.{column}" if column in columns else "NULL"

    def prefix_column(self, alias: str = "r") -> str:
        """The SQL of ``runs.prefix_s`` (schema 2)."""
        return self.column_or_null("runs", "prefix_s", alias)

    def _check_writable(self) -> None:
        """Fail now, not at the run's first write, where the file is read-only."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            self.db.execute("UPDATE meta SET value = value WHERE key = 'format'")
        finally:
            self.db.execute("ROLLBACK")

    def _stored_key(self) -> dict:
        return json.loads(self.db.execute("SELECT key_json FROM experiment").fetchone()[0])

    def _check_key(self, key: dict) -> None:
        stored = self._stored_key()
        key = json.loads(json.dumps(key, sort_keys=True))
        if stored == key:
            return
        differences = [
            f"{name} {json.dumps(stored.get(name))} there, {json.dumps(key.get(name))} now"
            for name in sorted(set(stored) | set(key))
            if stored.get(name) != key.get(name)
        ]
        raise StoreError(
            f"{self.path.parent} holds another experiment ({'; '.join(differences)}); pass --out with a new directory"
        )

    def transaction(self) -> _Transaction:
        return _Transaction(self.db)

    def close(self) -> None:
        """Close the file and release the directory's lock."""
        self.db.close()
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    # -- experiment and invocations --------------------------------------------------------
    def experiment(self) -> Experiment:
        row = self.db.execute(
            "SELECT command, suite_id, suite_json, seed, maps, rovers_json, budget_s, map_mode, created_at, versions_json,"
            " host_json, key_json FROM experiment"
        ).fetchone()
        return Experiment(
            row[0], row[1], json.loads(row[2]), row[3], row[4], json.loads(row[5]), row[6], row[7], row[8],
            json.loads(row[9]), json.loads(row[10]), json.loads(row[11]).get("budget_count"),
        )  # fmt: skip

    def begin_invocation(self, command: str, workers: int, versions: dict, host: dict, threads: int | None = None) -> int:
        with self.transaction():
            cursor = self.db.execute(
                "INSERT INTO invocations (command, started_at, outcome, workers, versions_json, host_json, threads)"
                " VALUES (?, ?, 'running', ?, ?, ?, ?)",
                (command, now(), workers, json.dumps(versions), json.dumps(host), threads),
            )
        return int(cursor.lastrowid)

    def finish_invocation(self, invocation: int, outcome: str, tasks_run: int) -> None:
        with self.transaction():
            self.db.execute(
                "UPDATE invocations SET finished_at = ?, outcome = ?, tasks_run = ? WHERE id = ?",
                (now(), outcome, tasks_run, invocation),
            )

    def invocations(self) -> list[dict]:
        threads = self.column_or_null("invocations", "threads", "i")
        rows = self.db.execute(
            f"SELECT id, command, started_at, finished_at, outcome, workers, tasks_run, {threads} FROM invocations i ORDER BY id"
        )
        names = ("id", "command", "started_at", "finished_at", "outcome", "workers", "tasks_run", "threads")
        return [dict(zip(names, row)) for row in rows]

    # -- planners, maps, queries -----------------------------------------------------------
    def planner_ids(self, specs: Iterable[PlannerSpec]) -> dict[str, int]:
        """Ids of the planner configurations, registering new ones."""
        ids = {}
        with self.transaction():
            for spec in specs:
                row = self.db.execute("SELECT id FROM planners WHERE label = ?", (spec.label,)).fetchone()
                if row is None:
                    position = self.db.execute("SELECT COUNT(*) FROM planners").fetchone()[0]
                    row = self.db.execute(
                        "INSERT INTO planners (label, name, params_json, target, tags, description, position)"
                        " VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING id",
                        (spec.label, spec.name, spec.params_json, spec.target, ",".join(sorted(spec.tags)), spec.description, position),
                    ).fetchone()
                ids[spec.label] = int(row[0])
        return ids

    def planners(self) -> list[dict]:
        rows = self.db.execute("SELECT id, label, name, params_json, target, tags, description FROM planners ORDER BY position")
        return [
            {"id": r[0], "label": r[1], "name": r[2], "params": json.loads(r[3]), "target": r[4], "tags": r[5], "description": r[6]}
            for r in rows
        ]

    def map_checksum(self, map_index: int) -> str | None:
        row = self.db.execute("SELECT checksum FROM maps WHERE map_index = ?", (map_index,)).fetchone()
        return None if row is None else row[0]

    def record_map(self, map_index: int, family: str, spec: dict, shape: tuple[int, int], cell_px: int,
                   meters_per_cell: float | None, obstacle_fraction: float, checksum: str,
                   arrays: dict[str, np.ndarray], queries: list[GoalQueries]) -> None:  # fmt: skip
        """Store a map's description, its figure arrays and its queries, in one transaction."""
        with self.transaction():
            self.db.execute(
                "INSERT INTO maps VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (map_index, family, json.dumps(spec), shape[0], shape[1], cell_px, meters_per_cell, obstacle_fraction, checksum),
            )
            self.db.executemany(
                "INSERT INTO map_arrays VALUES (?, ?, ?, ?, ?)",
                [(map_index, name, *encode_array(array)) for name, array in arrays.items()],
            )
            for g, gq in enumerate(queries):
                k = len(gq.starts)
                _insert_rows(
                    self.db, "queries", 9,
                    zip(repeat(map_index, k), repeat(g, k), range(k), repeat(gq.goal[0], k), repeat(gq.goal[1], k),
                        gq.starts[:, 0].tolist(), gq.starts[:, 1].tolist(), gq.band.tolist(), gq.optimum.astype(float).tolist()),
                )  # fmt: skip
                if gq.stated is not None:
                    stated = gq.stated
                    _insert_rows(
                        self.db, "scenario_queries", 6,
                        zip(repeat(map_index, k), repeat(g, k), range(k), stated.index.tolist(), stated.optimum.astype(float).tolist(),
                            (~stated.agrees).astype(int).tolist()),
                    )  # fmt: skip

    def queries(self, map_index: int) -> list[GoalQueries]:
        rows = np.array(
            self.db.execute(
                "SELECT goal_index, goal_row, goal_col, start_row, start_col, band, optimum FROM queries"
                " WHERE map_index = ? ORDER BY goal_index, rover_index",
                (map_index,),
            ).fetchall(),
            dtype=np.float64,
        ).reshape(-1, 7)
        stated = self._stated(map_index)
        out = []
        for g in np.unique(rows[:, 0]).astype(int):
            part = rows[rows[:, 0] == g]
            goal = (int(part[0, 1]), int(part[0, 2]))
            problems = None
            if stated is not None:
                mine = stated[stated[:, 0] == g]
                problems = StatedProblems(mine[:, 1].astype(np.int64), mine[:, 2].copy(), mine[:, 3] == 0)
            out.append(GoalQueries(goal, part[:, 3:5].astype(np.int64), part[:, 6].copy(), part[:, 5].astype(np.int64), problems))
        return out

    def _stated(self, map_index: int) -> np.ndarray | None:
        """(goal, scenario index, scenario optimum, data error) rows of a map read from a problem file, or None."""
        if not self.has_table("scenario_queries"):
            return None
        rows = self.db.execute(
            "SELECT goal_index, scenario_index, scenario_optimum, data_error FROM scenario_queries WHERE map_index = ?"
            " ORDER BY goal_index, rover_index",
            (map_index,),
        ).fetchall()
        return np.array(rows, dtype=np.float64).reshape(-1, 4) if rows else None

    def scenario_rows(self) -> dict[str, np.ndarray]:
        """Every query read from a problem file, with the file's account of it (empty columns for sampled suites)."""
        columns = (
            "q.map_index", "q.goal_index", "q.rover_index", "s.scenario_index", "q.band", "q.start_row", "q.start_col",
            "q.goal_row", "q.goal_col", "q.optimum", "s.scenario_optimum", "s.data_error",
        )  # fmt: skip
        names = [c.split(".")[1] for c in columns]
        if not self.has_table("scenario_queries"):
            return _columns([], names, text=set())
        sql = (
            f"SELECT {', '.join(columns)} FROM scenario_queries s JOIN queries q ON q.map_index = s.map_index"
            " AND q.goal_index = s.goal_index AND q.rover_index = s.rover_index ORDER BY q.map_index, s.scenario_index"
        )
        return _columns(self.db.execute(sql).fetchall(), names, text=set())

    def map_arrays(self, map_index: int) -> dict[str, np.ndarray]:
        rows = self.db.execute("SELECT name, dtype, shape_json, data FROM map_arrays WHERE map_index = ?", (map_index,))
        return {name: decode_array(dtype, shape, data) for name, dtype, shape, data in rows}

    def maps(self) -> list[dict]:
        rows = self.db.execute("SELECT map_index, family, spec_json, rows, cols, cell_px, meters_per_cell, obstacle_fraction FROM maps ORDER BY map_index")
        names = ("map_index", "family", "spec", "rows", "cols", "cell_px", "meters_per_cell", "obstacle_fraction")
        return [dict(zip(names, (r[0], r[1], json.loads(r[2]), *r[3:]))) for r in rows]

    # -- tasks -----------------------------------------------------------------------------
    def done_tasks(self) -> set[TaskKey]:
        rows = self.db.execute("SELECT p.label, r.map_index, r.goal_index, r.k FROM runs r JOIN planners p ON p.id = r.planner_id")
        return {TaskKey(*row) for row in rows}

    def forget_failed(self, labels: Iterable[str]) -> int:
        """Delete the failed tasks of these planners (so that they run again); returns how many."""
        with self.transaction():
            ids = [
                row[0]
                for label in labels
                for row in self.db.execute(
                    "SELECT r.id FROM runs r JOIN planners p ON p.id = r.planner_id WHERE p.label = ? AND r.status != 'done'", (label,)
                )
            ]
            for table in ("results", "paths", "value_maps"):
                self.db.executemany(f"DELETE FROM {table} WHERE run_id = ?", [(i,) for i in ids])  # noqa: S608 (fixed names)
            self.db.executemany("DELETE FROM runs WHERE id = ?", [(i,) for i in ids])
        return len(ids)

    def record_task(self, key: TaskKey, planner_id: int, seed: int, result: TaskResult, scored: ScoredRovers,
                    paths: dict[int, tuple[str, list]], invocation: int) -> None:  # fmt: skip
        """Store one finished task with its per-rover metrics, in one transaction."""
        plan = result.plan
        with self.transaction():
            run_id = self.db.execute(
                "INSERT INTO runs (planner_id, map_index, goal_index, k, status, message, detail, seed, setup_s, planning_s,"
                " init_s, setup_expansions, expansions, samples, peak_rss_bytes, rss_method, cuda_peak_bytes, device,"
                " worker_pid, worker_s, invocation_id, finished_at, prefix_s, call_s, cpu_s) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?,"
                " ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
                (
                    planner_id, key.map_index, key.goal_index, key.k, result.status, result.message, result.detail, seed,
                    plan.setup_seconds if plan else None, plan.planning_seconds if plan else None, result.init_seconds,
                    plan.setup_expansions if plan else None,
                    (plan.setup_expansions + int(scored.expansions.sum())) if plan else None,
                    int(scored.samples.sum()) if plan else None,
                    result.peak_rss_bytes, result.rss_method, result.cuda_peak_bytes, plan.device if plan else None,
                    result.worker_pid, result.worker_seconds, invocation, now(), plan.prefix_seconds if plan else None,
                    result.call_seconds, result.cpu_seconds,
                ),
            ).fetchone()[0]  # fmt: skip
            _insert_rows(self.db, "results", 16, scored.rows(run_id))
            self.db.executemany(
                "INSERT INTO paths VALUES (?, ?, ?, ?)",
                [(run_id, i, kind, json.dumps(points)) for i, (kind, points) in paths.items()],
            )
            if result.value_map is not None:
                self.db.execute("INSERT INTO value_maps VALUES (?, ?, ?, ?)", (run_id, *encode_array(result.value_map.astype(np.float32))))

    # -- reading back ----------------------------------------------------------------------
    def query_rows(self) -> dict[str, np.ndarray]:
        """Every scored query, one entry per column (cost and ratio are nan where the query failed)."""
        columns = (
            "p.label", "r.k", "r.map_index", "r.goal_index", "q.rover_index", "m.family", "q.band", "q.optimum",
            "q.start_row", "q.start_col", "x.status", "x.success", "x.valid", "x.cost", "x.ratio", "x.optimal",
            "x.collisions", "x.length_cells", "x.length_m", "x.smoothness", "x.clearance", "x.expansions", "x.samples",
        )  # fmt: skip
        sql = (
            f"SELECT {', '.join(columns)} FROM results x JOIN runs r ON r.id = x.run_id JOIN planners p ON p.id = r.planner_id"
            " JOIN maps m ON m.map_index = r.map_index JOIN queries q ON q.map_index = r.map_index"
            " AND q.goal_index = r.goal_index AND q.rover_index = x.rover_index ORDER BY p.position, r.k, r.map_index,"
            " r.goal_index, q.rover_index"
        )
        return _columns(self.db.execute(sql).fetchall(), [c.split(".")[1] for c in columns], text={"label", "family", "status"})

    def run_rows(self) -> dict[str, np.ndarray]:
        """Every task, one entry per column."""
        columns = (
            "p.label", "r.k", "r.map_index", "r.goal_index", "m.family", "r.status", "r.setup_s", "r.planning_s", "r.init_s",
            "r.expansions", "r.samples", "r.peak_rss_bytes", "r.cuda_peak_bytes", "r.device", "r.message",
        )  # fmt: skip
        added = ("prefix_s", "call_s", "cpu_s")  # later schemas' columns: NULL in older files
        columns += tuple(self.column_or_null("runs", name, "r") for name in added)
        sql = (
            f"SELECT {', '.join(columns)} FROM runs r JOIN planners p ON p.id = r.planner_id JOIN maps m ON"
            " m.map_index = r.map_index ORDER BY p.position, r.k, r.map_index, r.goal_index"
        )
        names = [c.split(".")[1] for c in columns[: -len(added)]] + list(added)
        return _columns(self.db.execute(sql).fetchall(), names, text={"label", "family", "status", "device", "message"})

    def sample_paths(self, map_index: int, goal_index: int) -> dict[tuple[str, int], dict[int, tuple[str, np.ndarray]]]:
        """Stored paths of one (map, goal): (planner, k) -> rover -> (kind, points)."""
        rows = self.db.execute(
            "SELECT p.label, r.k, s.rover_index, s.kind, s.points_json FROM paths s JOIN runs r ON r.id = s.run_id"
            " JOIN planners p ON p.id = r.planner_id WHERE r.map_index = ? AND r.goal_index = ?",
            (map_index, goal_index),
        )
        out: dict[tuple[str, int], dict[int, tuple[str, np.ndarray]]] = {}
        for label, k, rover, kind, points in rows:
            out.setdefault((label, k), {})[rover] = (kind, np.array(json.loads(points), dtype=np.float64).reshape(-1, 2))
        return out

    def value_maps(self) -> list[tuple[str, int, int, np.ndarray]]:
        """(planner, map, goal, values) of every stored value map."""
        rows = self.db.execute(
            "SELECT p.label, r.map_index, r.goal_index, v.dtype, v.shape_json, v.data FROM value_maps v JOIN runs r"
            " ON r.id = v.run_id JOIN planners p ON p.id = r.planner_id ORDER BY r.map_index, r.goal_index, p.position"
        )
        return [(label, m, g, decode_array(d, s, b)) for label, m, g, d, s, b in rows]

    def write_summary(self, aggregates: list[tuple], paired: list[tuple]) -> None:
        """Replace the aggregates and paired differences (recomputed from all stored results)."""
        with self.transaction():
            self.db.execute("DELETE FROM aggregates")
            self.db.execute("DELETE FROM paired")
            self.db.executemany("INSERT INTO aggregates VALUES (?, ?, ?, ?, ?, ?, ?, ?)", aggregates)
            self.db.executemany("INSERT INTO paired VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", paired)


def _columns(rows: list[tuple], names: list[str], text: set[str]) -> dict[str, np.ndarray]:
    out = {}
    for i, name in enumerate(names):
        values = [row[i] for row in rows]
        if name in text:
            out[name] = np.array(values, dtype=object)
        else:
            out[name] = _numbers(name, values)
    return out


def _numbers(name: str, values: list) -> np.ndarray:
    """A numeric column as floats (NULL as nan); a stored value that is no number is a StoreError, not a crash."""
    try:
        return np.array([np.nan if v is None else v for v in values], dtype=np.float64)
    except (TypeError, ValueError):
        bad = next(v for v in values if not isinstance(v, (int, float, type(None))))
        raise StoreError(
            f"column {name!r} holds {bad!r}, which is not a number (a results file written before the harness "
            "checked planners' answers); start a new experiment with another --out"
        ) from None


class _Committing:
    """Finish a transaction that is already open: COMMIT on success, ROLLBACK on error."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: object, error: object, trace: object) -> None:
        self.db.execute("COMMIT" if kind is None else "ROLLBACK")


class _Transaction:
    """``with store.transaction():`` -- BEGIN IMMEDIATE, COMMIT on success, ROLLBACK on error."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self) -> None:
        self.db.execute("BEGIN IMMEDIATE")

    def __exit__(self, kind: object, error: object, trace: object) -> None:
        self.db.execute("COMMIT" if kind is None else "ROLLBACK")
