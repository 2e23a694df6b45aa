"""Bad files and directories (issue #15, rows 7-14, 16, 17): one line and exit code 2, nothing lost, nothing poisoned.

Each case goes through the real command line (click's runner, in this process;
a second process only where the case needs one: a run holding the results
directory, a build holding its scratch directory).  Read-only cases use
``chattr +i`` when the tests run as root, whom file modes do not stop.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
import time
import zlib
from collections.abc import Iterator
from contextlib import closing
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from compare.cli.main import cli
from compare.results.store import LOCK_NAME, Store
from learned import storage
from learned.datasets import build_dataset, preset
from planners import make
from terrain import Terrain, TerrainError, TerrainFileError, load_occupancy, load_orbital, loaders
from terrain.moves import fixed_point_scale, max_finite_cost

TESTS = Path(__file__).parent
RUN = ["run", "--planners", "astar", "--suite", "grid16-v1", "--maps", "2", "--rovers", "2", "--workers", "1"]


def _invoke(args: list[str]) -> tuple[int, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args])
    return result.exit_code, result.output.strip()


def _fails(args: list[str], *expected: str) -> str:
    """The command ends with exit code 2 and a single ``error: ...`` line holding every ``expected`` text."""
    code, output = _invoke(args)
    assert code == 2, output
    assert len(output.splitlines()) == 1 and output.lower().startswith("error: ") and "Traceback" not in output, output
    for text in expected:
        assert text in output, output
    return output


def _succeeds(args: list[str]) -> str:
    code, output = _invoke(args)
    assert code == 0 and "Traceback" not in output, output
    return output


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _tasks(directory: Path) -> int:
    """Tasks stored in an experiment (0 while its file or schema is not written yet)."""
    if not (directory / "results.sqlite").exists():
        return 0
    with closing(sqlite3.connect(f"{(directory / 'results.sqlite').as_uri()}?mode=ro", uri=True)) as db:
        if not db.execute("SELECT COUNT(*) FROM sqlite_master WHERE name = 'runs'").fetchone()[0]:
            return 0
        return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]


@contextlib.contextmanager
def _read_only(*paths: Path) -> Iterator[None]:
    """Make ``paths`` unwritable for this process (root included), then restore them."""
    if os.geteuid() == 0:
        if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", *map(str, paths)], capture_output=True).returncode:
            pytest.skip("running as root on a file system without chattr +i: cannot make a file read-only")
        try:
            yield
        finally:
            subprocess.run(["chattr", "-i", *map(str, paths)], check=True)
        return
    modes = {path: path.stat().st_mode for path in paths}
    for path in paths:
        path.chmod(0o555 if path.is_dir() else 0o444)
    try:
        yield
    finally:
        for path, mode in modes.items():
            path.chmod(mode)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished experiment; tests copy it before they change anything."""
    out = tmp_path_factory.mktemp("experiment") / "exp"
    _succeeds([*RUN, "--out", out])
    return out


@pytest.fixture()
def copy(experiment: Path, tmp_path: Path) -> Path:
    target = tmp_path / "exp"
    shutil.copytree(experiment, target)
    return target


# ------------------------------------------------------------------ row 9: one run per results directory


@pytest.mark.timeout(180)
def test_a_second_run_is_refused_with_the_first_runs_pid_and_a_killed_run_leaves_no_stale_lock(tmp_path: Path) -> None:
    out = tmp_path / "shared"
    code = "import planners; planners.register('slow', 'harness_planners:SlowPlanner'); from compare.cli.main import main; main()"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    first = subprocess.Popen(
        [sys.executable, "-c", code, *RUN[:2], "slow:delay=2", *RUN[3:], "--out", str(out)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        lock = out / LOCK_NAME
        while not (lock.exists() and lock.read_text().strip() == str(first.pid)):
            assert first.poll() is None and time.monotonic() < deadline, "the first run never locked its directory"
            time.sleep(0.05)
        _fails([*RUN, "--out", out], f"{out} is in use by another compare run (pid {first.pid})")
        assert first.poll() is None  # it was refused while the first run held the directory (4 tasks of 2 s each)
        os.kill(first.pid, signal.SIGKILL)
        first.wait(timeout=30)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    done = _tasks(out)
    _succeeds([*RUN, "--out", out])  # the kernel dropped the dead run's lock
    assert _tasks(out) == done + 2 * 2  # astar's 2 maps x 2 goals, the slow planner's tasks kept


# ------------------------------------------------------------------ row 7: half-created stores


def test_an_empty_results_file_left_by_a_failed_creation_does_not_block_the_corrected_command(tmp_path: Path) -> None:
    out = tmp_path / "half"
    out.mkdir()
    with closing(sqlite3.connect(out / "results.sqlite")) as db:  # what a creation rolled back leaves: a file, no tables
        db.execute("PRAGMA journal_mode=WAL")
    _succeeds([*RUN, "--out", out])
    assert _tasks(out) == 4


def test_an_experiment_without_any_task_is_replaced_but_one_with_tasks_is_kept(copy: Path, tmp_path: Path) -> None:
    out = tmp_path / "started"
    other = {"suite": {"id": "grid16-v1"}, "seed": 0, "maps": 2, "rovers": [2], "budget_s": None, "map_mode": "oracle"}
    Store.create_or_open(out, other, "compare run (failed before its first task)", {}, {}).close()
    _succeeds([*RUN, "--out", out])
    assert _tasks(out) == 4
    before = _sha256(copy / "results.sqlite")
    _fails([*RUN, "--seed", "1", "--out", copy], "holds another experiment", "seed 0 there, 1 now")
    assert _sha256(copy / "results.sqlite") == before


def test_a_foreign_sqlite_file_is_refused_not_replaced(tmp_path: Path) -> None:
    out = tmp_path / "foreign"
    out.mkdir()
    with closing(sqlite3.connect(out / "results.sqlite")) as db:
        db.execute("CREATE TABLE notes (text TEXT)")
        db.execute("INSERT INTO notes VALUES ('keep me')")
        db.commit()
    _fails([*RUN, "--out", out], "is not a roverbench results file", "no such table: meta")
    with closing(sqlite3.connect(out / "results.sqlite")) as db:
        assert db.execute("SELECT text FROM notes").fetchall() == [("keep me",)]


# ------------------------------------------------------------------ row 11: OS errors on --out


def test_os_errors_on_out_are_one_line(tmp_path: Path, copy: Path) -> None:
    (tmp_path / "a-file").write_text("not a directory")
    _fails([*RUN, "--out", tmp_path / "a-file" / "exp"], "cannot create the results directory", "Not a directory")
    (tmp_path / "db-is-a-dir" / "results.sqlite").mkdir(parents=True)
    _fails([*RUN, "--out", tmp_path / "db-is-a-dir"], "results.sqlite is a directory")
    locked = tmp_path / "locked"
    locked.mkdir()
    with _read_only(locked):
        _fails([*RUN, "--out", locked / "exp"], "cannot create the results directory")
        _fails([*RUN, "--out", locked], "cannot write to the results directory")
    with _read_only(copy / "results.sqlite"):
        _fails([*RUN, "--out", copy], "cannot write", "readonly database")
    _succeeds(["report", copy])  # nothing was poisoned on the way


def test_output_paths_that_cannot_be_directories_stop_every_command_before_work(dataset: Path, tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "a-file").write_text("not a directory")
    under_a_file = tmp_path / "a-file" / "out"
    train = ["train", "--model", "dcnn", "--dataset", dataset, "--epochs", "1", "--no-progress"]
    _fails([*train, "--out", under_a_file], "cannot create the run directory", "Not a directory")
    _fails(["reproduce", "paper", "--scale", "tiny", "--out", under_a_file], "cannot create the output directory")
    _fails(["reproduce", "paper", "--scale", "tiny", "--device", "banana", "--out", tmp_path / "rp"], "device 'banana'")
    assert not (tmp_path / "rp").exists()
    for command in (RUN, train, ["dataset", "build", "--preset", "tiny-grid16"], ["reproduce", "paper", "--scale", "tiny"]):
        _fails([*command, "--out", ""], "'--out'", "an empty path names no directory")
    (tmp_path / "empty").mkdir()
    monkeypatch.chdir(tmp_path / "empty")
    _fails(["dataset", "build", "--preset", "tiny-grid16", "--out", "."], "holds the working directory")


def test_training_on_a_dataset_without_test_maps_is_one_line(tmp_path: Path) -> None:
    out = tmp_path / "two-maps"
    _succeeds(["dataset", "build", "--generator", "grid-rects-v1", "--size", "16", "--maps", "2", "--no-progress", "--out", out])
    _fails(["train", "--model", "dcnn", "--dataset", out, "--epochs", "1", "--out", tmp_path / "run"], "the test split has no maps")


# ------------------------------------------------------------------ row 10: read-only experiments


def test_report_and_export_read_an_experiment_without_writing_to_it(copy: Path, tmp_path: Path) -> None:
    before = _sha256(copy / "results.sqlite")
    _succeeds(["report", copy])
    _succeeds(["export", copy, "--csv", "--ompl"])
    assert _sha256(copy / "results.sqlite") == before  # no aggregates written back
    aggregates = (copy / "export" / "aggregates.csv").read_text().splitlines()
    assert aggregates[0] == "planner,k,family,metric,value,ci_low,ci_high,n" and any(
        ",success_rate,1.0," in r for r in aggregates
    )


def test_report_and_export_work_on_a_read_only_experiment(copy: Path, tmp_path: Path) -> None:
    files = sorted(os.listdir(copy))
    with _read_only(copy / "results.sqlite", copy):
        _fails(["report", copy], f"cannot write into {copy}", "pass --to")
        _fails(["export", copy, "--csv"], f"cannot write into {copy / 'export'}", "pass --to")
        assert "wrote" in _succeeds(["report", copy, "--to", tmp_path / "report"])
        _succeeds(["export", copy, "--csv", "--ompl", "--to", tmp_path / "export"])
        assert sorted(os.listdir(copy)) == files
    assert "astar" in (tmp_path / "report" / "report.md").read_text()
    assert len((tmp_path / "export" / "queries.csv").read_text().splitlines()) == 1 + 2 * 2 * 2  # header + maps x goals x K
    with _read_only(copy / "results.sqlite"):  # a read-only file in a writable directory reports in place
        _succeeds(["report", copy])


# ------------------------------------------------------------------ row 8: dataset build never deletes what it did not make


def _build(out: Path, *more: str) -> list[str]:
    return ["dataset", "build", "--preset", "tiny-grid16", "--maps", "3", "--workers", "1", "--no-progress", "--out", out, *more]


def test_dataset_build_refuses_a_partial_directory_it_did_not_make(tmp_path: Path) -> None:
    out, partial = tmp_path / "data", tmp_path / "data.partial"
    partial.mkdir()
    (partial / "notes.txt").write_text("precious")
    _fails(_build(out), f"{partial} exists and was not made by a dataset build")
    (partial / storage.BUILD_MARKER).write_text("1\n")  # a marker does not license deleting foreign files
    _fails(_build(out), "holds files a dataset build did not write (notes.txt)")
    assert (partial / "notes.txt").read_text() == "precious" and not out.exists()
    (partial / "notes.txt").unlink()
    (partial / "cost.npy").write_bytes(b"half written")  # a killed build's leftovers are replaced
    assert "wrote 3 maps" in _succeeds(_build(out))
    assert not partial.exists() and storage.BUILD_MARKER not in os.listdir(out)


def test_dataset_build_refuses_a_partial_directory_another_build_is_writing(tmp_path: Path) -> None:
    out, partial = tmp_path / "data", tmp_path / "data.partial"
    partial.mkdir()
    (partial / storage.BUILD_MARKER).write_text("")
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, sys, time; f = open(sys.argv[1], 'r+'); fcntl.lockf(f, fcntl.LOCK_EX); "
         "print('locked', flush=True); time.sleep(60)", str(partial / storage.BUILD_MARKER)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "locked"
        _fails(_build(out), f"{partial} is being written by another dataset build")
        assert partial.exists()
    finally:
        holder.kill()
        holder.wait()


# ------------------------------------------------------------------ rows 12-14: dataset manifests and bytes


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dataset") / "tiny"
    build_dataset(preset("tiny-grid16", maps=7), out, workers=1, preset_name="tiny-grid16")
    return out


def _resign(directory: Path, manifest: dict, name: str, array: np.ndarray) -> None:
    """Replace an array and update its manifest entry and checksums, as a careful forger would."""
    path = directory / f"{name}.npy"
    np.save(path, array, allow_pickle=True)
    shape, dtype, _, offset = storage._header(path)
    whole, blocks = storage._hash_file(path, offset, storage.BLOCK_BYTES)
    manifest["arrays"][name].update(dtype=dtype.str, shape=list(shape), header_bytes=offset, sha256=whole, block_sha256=blocks,
                                    data_bytes=int(np.prod(shape)) * dtype.itemsize)  # fmt: skip


MANIFEST_EDITS = {
    "counts removed": (lambda m, d: m.pop("counts"), "manifest field 'counts.maps' is missing"),
    "grid removed": (lambda m, d: m.pop("grid"), "manifest field 'grid.shape' is missing"),
    "arrays a list": (lambda m, d: m.update(arrays=[]), "field 'arrays' must map array names to entries"),
    "more maps than stored": (lambda m, d: m["counts"].update(maps=50), "manifest field 'counts.maps' is 50"),
    "goals per map edited": (lambda m, d: m["counts"].update(goals_per_map=3, samples=21), "'counts.goals_per_map' is 3"),
    "starts per goal raised": (lambda m, d: m["counts"].update(starts_per_goal=9), "'counts.starts_per_goal' is 9"),
    "object array re-signed": (
        lambda m, d: _resign(d, m, "map_seed", np.array([object()] * 7, dtype=object)),
        "holds Python objects, which are never unpickled",
    ),
    "starts off the map re-signed": (
        lambda m, d: _resign(d, m, "start", np.load(d / "start.npy") + 100),
        "lies outside the 16x16 grid",
    ),
}


@pytest.mark.parametrize("case", list(MANIFEST_EDITS))
def test_a_bad_manifest_is_one_line_in_info_verify_train_and_run(case: str, dataset: Path, tmp_path: Path) -> None:
    edit, expected = MANIFEST_EDITS[case]
    bad = tmp_path / "bad"
    shutil.copytree(dataset, bad)
    manifest = json.loads((bad / "manifest.json").read_text())
    edit(manifest, bad)
    (bad / "manifest.json").write_text(json.dumps(manifest))
    _fails(["dataset", "info", bad], expected)
    _fails(["dataset", "info", "--verify", bad], expected)
    _fails(["train", "--model", "dbcnn", "--dataset", bad, "--epochs", "1", "--no-progress", "--out", tmp_path / "run"], expected)
    _fails(["run", "--planners", "astar", "--suite", bad, "--out", tmp_path / "results"], "not a usable expert dataset", expected)
    assert not (tmp_path / "results").exists()  # a dataset error, never a planner's failure in a results store


def test_changed_bytes_under_an_untouched_manifest_are_one_line(dataset: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(dataset, bad)
    cost = np.load(bad / "cost.npy", mmap_mode="r+")
    cost[0, 5, 5] = 7.0 if cost[0, 5, 5] != 7.0 else 3.0
    cost.flush()
    del cost
    _succeeds(["dataset", "info", bad])  # headers and sizes are intact
    _fails(["dataset", "info", "--verify", bad], "cost.npy: sha256")
    _fails(["run", "--planners", "astar", "--suite", bad, "--out", tmp_path / "results"], "cost.npy: bytes", "do not match")
    _fails(
        ["train", "--model", "dbcnn", "--dataset", bad, "--epochs", "1", "--no-progress", "--out", tmp_path / "run"], "cost.npy"
    )


# ------------------------------------------------------------------ row 16: image size limit before decoding


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png_claiming(path: Path, rows: int, cols: int, idat: bytes = b"") -> Path:
    header = struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0)  # 8-bit gray
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b""))
    return path


def _tiff_claiming(path: Path, rows: int, cols: int) -> Path:
    tags = [(256, 4, 1, cols), (257, 4, 1, rows), (258, 3, 1, 8), (259, 3, 1, 1), (262, 3, 1, 1), (273, 4, 1, 8),
            (278, 4, 1, rows), (279, 4, 1, 1)]  # fmt: skip
    directory = struct.pack("<H", len(tags)) + b"".join(struct.pack("<HHII", *tag) for tag in tags) + struct.pack("<I", 0)
    path.write_bytes(b"II*\x00" + struct.pack("<I", 8) + directory)
    return path


def test_images_claiming_too_many_pixels_are_refused_from_their_header(tmp_path: Path) -> None:
    limit = f"limit of {loaders.MAX_PIXELS / 1e6:.0f} megapixels"
    with pytest.raises(TerrainFileError, match=rf"huge.png: is 100000x100000 px .*{limit}"):
        load_occupancy(_png_claiming(tmp_path / "huge.png", 100_000, 100_000))
    with pytest.raises(TerrainFileError, match=rf"huge.tif: is 100000x100000 px .*{limit}"):
        load_occupancy(_tiff_claiming(tmp_path / "huge.tif", 100_000, 100_000))
    with pytest.raises(TerrainFileError, match=rf"dem.tif: is 100000x100000 px .*{limit}"):
        load_orbital(None, _tiff_claiming(tmp_path / "dem.tif", 100_000, 100_000), meters_per_pixel=1.0)
    # a decompression bomb's shape: a few hundred compressed bytes of a 20 000 x 20 000 image, refused before decoding
    bomb = _png_claiming(tmp_path / "bomb.png", 20_000, 20_000, zlib.compress(bytes(20_001) * 16))
    assert len(bomb.read_bytes()) < 1_000
    with pytest.raises(TerrainFileError, match="bomb.png: is 20000x20000 px"):
        load_occupancy(bomb)


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".bmp"])
def test_the_pixel_limit_reads_each_formats_header(suffix: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / f"map{suffix}"
    cv2.imwrite(str(path), np.full((20, 30), 255, np.uint8))
    monkeypatch.setattr(loaders, "MAX_PIXELS", 600)
    assert load_occupancy(path).shape == (20, 30)
    monkeypatch.setattr(loaders, "MAX_PIXELS", 599)
    with pytest.raises(TerrainFileError, match=rf"map\{suffix}: is 20x30 px"):
        load_occupancy(path)


def test_a_jpeg_with_fill_bytes_before_a_marker_is_read_and_its_size_checked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    encoded = cv2.imencode(".jpg", np.full((20, 30), 255, np.uint8))[1].tobytes()
    path = tmp_path / "filled.jpg"
    path.write_bytes(encoded[:2] + b"\xff\xff" + encoded[2:])  # two fill bytes after SOI, which T.81 allows
    assert cv2.imread(str(path)) is not None and load_occupancy(path).shape == (20, 30)
    monkeypatch.setattr(loaders, "MAX_PIXELS", 599)
    with pytest.raises(TerrainFileError, match="filled.jpg: is 20x30 px"):
        load_occupancy(path)


def test_an_image_format_without_a_size_check_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "map.pgm"
    cv2.imwrite(str(path), np.full((4, 4), 255, np.uint8))
    with pytest.raises(TerrainFileError, match="not a PNG, JPEG, BMP or TIFF file"):
        load_occupancy(path)


# ------------------------------------------------------------------ row 17: costs exact integer search cannot hold


def test_a_terrain_refuses_costs_whose_integer_search_would_overflow() -> None:
    with pytest.raises(TerrainError, match=r"must be <= 4\.976e\+13 on a 8x8 map, or exact integer search would overflow"):
        Terrain(np.full((8, 8), 1e308))
    limit = max_finite_cost((8, 8))
    cost = np.full((8, 8), limit)
    cost[3, 2:6] = np.inf
    with pytest.raises(TerrainError, match=r"found .* at cell \(0, 0\)"):
        Terrain(np.where(np.isfinite(cost), np.nextafter(limit, np.inf), cost))
    world = Terrain(cost)  # at the limit itself every exact planner still plans
    for name in ("dijkstra", "astar", "theta_star", "dstar_lite"):
        plan = make(name).plan(world, (0, 0), [(7, 7), (6, 1)])
        assert all(status.value == "solved" for status in plan.statuses), name
    with pytest.raises(ValueError, match="too large for exact integer search"):
        fixed_point_scale(np.full((8, 8), 1e308))  # a bare array: a clear error, not a math domain error


def test_a_file_error_crosses_process_boundaries_intact():
    """Workers send exceptions to the parent by pickling: the error must come back as itself, message and all."""
    import pickle

    from terrain import TerrainFileError

    error = pickle.loads(pickle.dumps(TerrainFileError("maps/x.map", "line 3: expected 'height N'")))
    assert isinstance(error, TerrainFileError) and str(error) == "maps/x.map: line 3: expected 'height N'"
    assert (error.path, error.problem) == ("maps/x.map", "line 3: expected 'height N'")
