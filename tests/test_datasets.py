"""Expert datasets: exact labels, reproducible sampling, lazy checked storage, the CLI and the figure."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from reference import legal_moves, networkx_costs_to

from learned import storage
from learned.dataset_figure import dataset_figure_from
from learned.datasets import (
    PRESETS,
    DatasetConfig,
    DatasetCorruptError,
    DatasetError,
    build_dataset,
    goal_image,
    label_map,
    open_dataset,
    preset,
    split_assignment,
)

ACTIONS = [(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)]


@pytest.fixture(scope="module")
def grid_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("grid") / "tiny"
    build_dataset(preset("tiny-grid16", maps=21), out, workers=1, preset_name="tiny-grid16")
    return out


@pytest.fixture(scope="module")
def mars_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("mars") / "tiny"
    build_dataset(preset("tiny-mars64", maps=7), out, workers=2, preset_name="tiny-mars64")
    return out


def check_labels(cost, goal, ctg, mask, label, reachable):
    """Every stored label against the move rule restated in tests/reference.py."""
    h, w = cost.shape
    for r in range(h):
        for c in range(w):
            moves = dict(legal_moves(cost, r, c)) if math.isfinite(cost[r, c]) else {}
            if not reachable[r, c]:
                assert np.isinf(ctg[r, c]) and mask[r, c] == 0 and label[r, c] == -1
                continue
            if (r, c) == goal:
                assert ctg[r, c] == 0 and mask[r, c] == 0 and label[r, c] == -1
                continue
            optimal = set()
            for a, (dr, dc) in enumerate(ACTIONS):
                v = (r + dr, c + dc)
                if v in moves and math.isclose(ctg[v] + moves[v], ctg[r, c], rel_tol=1e-12, abs_tol=1e-9):
                    optimal.add(a)
            bits = {a for a in range(8) if mask[r, c] >> a & 1}
            assert bits == optimal, (r, c)  # every optimal action, and only those
            assert label[r, c] == min(bits)


def test_labels_are_the_exact_optimal_actions_with_all_ties(grid_dir):
    data = open_dataset(grid_dir)
    for i in range(len(data)):
        sample = data[i]
        for g in range(data.goals_per_map):
            goal = tuple(int(v) for v in sample.goal[g])
            check_labels(
                sample.terrain.cost, goal, sample.cost_to_go[g], sample.action_mask[g], sample.label[g], sample.reachable[g]
            )


def test_cost_to_go_matches_networkx_and_unreachable_cells_are_flagged(grid_dir):
    data = open_dataset(grid_dir)
    seen_unreachable_free = False
    for i in range(0, len(data), 4):
        sample = data[i]
        goal = tuple(int(v) for v in sample.goal[0])
        reference = networkx_costs_to(sample.terrain.cost, goal)
        assert np.array_equal(np.isinf(reference), ~sample.reachable[0])
        finite = np.isfinite(reference)
        assert np.allclose(sample.cost_to_go[0][finite], reference[finite], rtol=1e-12)
        seen_unreachable_free |= bool((sample.terrain.free & ~sample.reachable[0]).any())
    assert seen_unreachable_free  # the maps do have free pockets cut off from the goal


def test_mars_labels_use_the_slope_costs_and_images_keep_both_channels(mars_dir):
    data = open_dataset(mars_dir)
    assert data.image_shape == (2, 64, 64) and data.grid_shape == (16, 16) and data.cell_px == 4
    assert data.manifest["image"]["channels"] == ["gray", "edges"]
    sample = data[3]
    assert (sample.terrain.cost[sample.terrain.free] > 1).any()  # weighted, not uniform
    for g in range(data.goals_per_map):
        goal = tuple(int(v) for v in sample.goal[g])
        check_labels(sample.terrain.cost, goal, sample.cost_to_go[g], sample.action_mask[g], sample.label[g], sample.reachable[g])
    rebuilt = data.regenerate(3)
    assert np.array_equal(rebuilt.cost, sample.terrain.cost) and np.array_equal(rebuilt.image, sample.terrain.image)


def test_goals_and_starts_are_free_reachable_and_reproducible(grid_dir):
    data = open_dataset(grid_dir)
    for i in range(len(data)):
        sample = data[i]
        assert len({tuple(g) for g in sample.goal.tolist()}) == data.goals_per_map  # distinct goals
        for g in range(data.goals_per_map):
            goal = tuple(int(v) for v in sample.goal[g])
            assert sample.terrain.is_free(goal)
            for start in sample.start[g].tolist():
                assert tuple(start) != goal and sample.reachable[g][tuple(start)]
    again = label_map(preset("tiny-grid16", maps=21), 5)
    assert np.array_equal(again.goal, data[5].goal) and np.array_equal(again.start, data[5].start)
    assert again.map_seed == data[5].map_seed


def test_more_goals_than_a_map_has_cells_are_refused_not_repeated():
    crowded = DatasetConfig("grid-rects-v1", {"size": 8}, maps=1, goals_per_map=65, starts_per_goal=1)  # 64 cells
    with pytest.raises(DatasetError, match="no map able to hold 65 goal"):
        label_map(crowded, 0)


def test_starts_respect_the_distance_band(tmp_path):
    config = DatasetConfig(
        "grid-rects-v1", {"size": 20}, maps=6, goals_per_map=2, starts_per_goal=5, start_band=(6.0, 9.0), seed=3
    )
    data = build_dataset(config, tmp_path / "band", workers=1)
    for sample in data:
        for g in range(2):
            optimal = sample.cost_to_go[g][sample.start[g][:, 0], sample.start[g][:, 1]]
            assert ((optimal >= 6.0) & (optimal <= 9.0)).all()
    assert data.manifest["start_band"] == [6.0, 9.0]


def test_a_build_reports_the_growing_count_of_maps_written(tmp_path):
    reports = []
    build_dataset(preset("tiny-grid16", maps=9), tmp_path / "d", workers=2, progress=lambda *report: reports.append(report))
    assert {(label, total, note) for label, _, total, note in reports} == {("grid-rects-v1 x9", 9, "")}
    done = [report[1] for report in reports]
    assert done[0] == 0 and done[-1] == 9 and done == sorted(done)  # 0 first: the workers are started


def test_same_arguments_give_byte_identical_arrays_whatever_the_worker_count(tmp_path, grid_dir):
    build_dataset(preset("tiny-grid16", maps=21), tmp_path / "two", workers=2, preset_name="tiny-grid16")
    one = json.loads((grid_dir / "manifest.json").read_text())["arrays"]
    two = json.loads((tmp_path / "two" / "manifest.json").read_text())["arrays"]
    assert one.keys() == two.keys()
    for name in one:
        assert one[name]["sha256"] == two[name]["sha256"], name
        assert (grid_dir / f"{name}.npy").read_bytes() == (tmp_path / "two" / f"{name}.npy").read_bytes()


def test_split_is_one_seventh_test_by_map_and_deterministic(grid_dir):
    data = open_dataset(grid_dir)
    train, test = data.indices("train"), data.indices("test")
    assert len(test) == 3 and len(train) == 18 and not set(train) & set(test)
    assert data.manifest["split"]["test"] == 3
    assert np.array_equal(split_assignment(21, 0), data.array("split"))
    assert not np.array_equal(split_assignment(700, 0), split_assignment(700, 1))
    assert split_assignment(700, 0).sum() == 100
    assert [data[int(i)].split for i in test] == ["test"] * 3


def test_manifest_is_self_describing(grid_dir):
    manifest = json.loads((grid_dir / "manifest.json").read_text())
    assert manifest["format"] == "roverbench-expert-dataset" and manifest["format_version"] == 1
    assert manifest["generator"]["id"] == "grid-rects-v1" and manifest["generator"]["params"]["size"] == 16
    assert manifest["seed"] == 0 and manifest["preset"] == "tiny-grid16" and manifest["roverbench_version"]
    assert manifest["counts"] == {"maps": 21, "goals_per_map": 2, "starts_per_goal": 4, "samples": 42}
    for name, entry in manifest["arrays"].items():
        assert entry["file"] == f"{name}.npy" and len(entry["sha256"]) == 64
        assert np.load(grid_dir / entry["file"], allow_pickle=False).shape == tuple(entry["shape"])


def corrupt_copy(source, target, mutate):
    target.mkdir()
    for path in source.iterdir():
        (target / path.name).write_bytes(path.read_bytes())
    mutate(target)
    return target


def flip_byte(path, position):
    data = bytearray(path.read_bytes())
    data[position] ^= 0x01
    path.write_bytes(bytes(data))


def is_memory_mapped(array):
    while array is not None:
        if isinstance(array, np.memmap):
            return True
        array = array.base
    return False


def test_opening_is_lazy_and_a_flipped_data_byte_is_caught_before_use(tmp_path, grid_dir):
    offset = json.loads((grid_dir / "manifest.json").read_text())["arrays"]["cost_to_go"]["header_bytes"]
    bad = corrupt_copy(grid_dir, tmp_path / "flipped", lambda d: flip_byte(d / "cost_to_go.npy", offset + 5))
    data = open_dataset(bad)  # opening hashes nothing, so it cannot notice ...
    assert is_memory_mapped(data.array("cost_to_go"))
    with pytest.raises(DatasetCorruptError, match=r"cost_to_go.npy: bytes .* do not match their checksum"):
        data[0]  # ... but the first read of the damaged block does
    with pytest.raises(DatasetCorruptError, match="cost_to_go.npy: sha256"):
        open_dataset(bad).verify()
    open_dataset(grid_dir).verify()  # the original is intact


def test_taking_scattered_rows_reads_and_verifies_only_their_blocks(tmp_path, monkeypatch):
    monkeypatch.setattr(storage, "BLOCK_BYTES", 4 * 8)  # 4 rows of 8 bytes per checksummed block
    values = np.arange(40 * 2, dtype=np.int32).reshape(40, 2)
    storage.allocate(tmp_path / "s", {"values": (values.shape, values.dtype)})["values"][:] = values
    storage.finalize(tmp_path / "s", ["values"], {})
    offset = json.loads((tmp_path / "s" / "manifest.json").read_text())["arrays"]["values"]["header_bytes"]
    flip_byte(tmp_path / "s" / "values.npy", offset + 8 * 21)  # row 21, in block 5 (rows 20-23)
    store = storage.ArrayStore(tmp_path / "s")
    rows = np.array([0, 1, 2, 9, 30, 31, 39])
    assert np.array_equal(store.take("values", rows), values[rows])  # blocks 0, 2, 7 and 9 only: the damage is never read
    assert store.take("values", np.array([], dtype=np.int64)).shape == (0, 2)
    with pytest.raises(DatasetCorruptError, match="do not match their checksum"):
        store.take("values", np.array([3, 22]))
    for bad in ([5, 3], [38, 40], [-1, 2]):
        with pytest.raises(IndexError, match="increasing indices"):
            store.take("values", np.array(bad))


@pytest.mark.parametrize(
    ("mutate", "error", "message"),
    [
        (
            lambda d: (d / "label.npy").write_bytes((d / "label.npy").read_bytes()[:-7]),
            DatasetCorruptError,
            "label.npy: truncated",
        ),
        (
            lambda d: (d / "goal.npy").write_bytes((d / "goal.npy").read_bytes() + b"\0"),
            DatasetCorruptError,
            "goal.npy: longer than its data",
        ),
        (lambda d: (d / "image.npy").unlink(), DatasetCorruptError, "image.npy: missing"),
        (lambda d: (d / "manifest.json").unlink(), DatasetError, "no manifest.json"),
        (lambda d: (d / "manifest.json").write_text("{not json"), DatasetCorruptError, "not a valid manifest"),
        (lambda d: (d / "cost.npy").write_bytes(b"\x93NUMPY garbage"), DatasetCorruptError, "cost.npy: unreadable .npy header"),
        (
            lambda d: (d / "start.npy").write_bytes((d / "start.npy").read_bytes().replace(b"(21, 2, 4, 2)", b"(21, 2, 2, 4)")),
            DatasetCorruptError,
            r"start.npy: header says <i4 \[21, 2, 2, 4\] but the manifest says <i4 \[21, 2, 4, 2\]",
        ),
    ],
)
def test_truncated_or_tampered_files_are_reported_on_open(tmp_path, grid_dir, mutate, error, message):
    bad = corrupt_copy(grid_dir, tmp_path / "bad", mutate)
    with pytest.raises(error, match=message):
        open_dataset(bad)


def test_bad_configurations_and_outputs_are_rejected(tmp_path, grid_dir):
    with pytest.raises(DatasetError, match="maps must be a positive integer"):
        DatasetConfig("grid-rects-v1", maps=0)
    with pytest.raises(DatasetError, match="start_band"):
        DatasetConfig("grid-rects-v1", maps=1, start_band=(5.0, 2.0))
    with pytest.raises(DatasetError, match="unknown dataset preset"):
        preset("paper-grid-64")
    with pytest.raises(DatasetError, match="already exists"):
        build_dataset(preset("tiny-grid16", maps=2), grid_dir, workers=1)
    impossible = DatasetConfig("grid-rects-v1", {"size": 8}, maps=1, start_band=(500.0, 600.0))
    with pytest.raises(DatasetError, match="no map able to hold"):
        build_dataset(impossible, tmp_path / "never", workers=1)
    with pytest.raises(DatasetError, match="split must be"):
        open_dataset(grid_dir).indices("validation")


def test_presets_cover_the_paper_datasets():
    assert PRESETS["paper-grid64"].maps == 10_000 and PRESETS["paper-grid64"].params == {"size": 64}
    mars = PRESETS["paper-mars128"]
    assert mars.maps == 10_000 and mars.generator == "mars-synth-v1" and mars.params["size"] == 128
    assert PRESETS["mars128-rover25"].params["max_slope_deg"] == 25.0


def test_goal_image_marks_the_goal_cell_pixels():
    image = goal_image((3, 5), (1, 4), cell_px=4)
    assert image.shape == (12, 20) and image.sum() == 16 and image[4:8, 16:20].all()


def test_dataset_figure_is_written(tmp_path, grid_dir, mars_dir):
    import matplotlib.image

    out = dataset_figure_from(open_dataset(grid_dir), open_dataset(mars_dir), tmp_path / "fig.png")
    picture = matplotlib.image.imread(out)
    assert picture.shape[1] > 3 * picture.shape[0] and picture.std() > 0.1


# ------------------------------------------------------------------ the CLI


def cli():
    from compare.cli.main import cli as command

    return command


def test_cli_build_and_info(tmp_path):
    runner = CliRunner()
    out = tmp_path / "cli"
    result = runner.invoke(
        cli(),
        [
            "dataset",
            "build",
            "--generator",
            "grid-maze-v1",
            "--size",
            "11x15",
            "--param",
            "decimation=0.2",
            "--maps",
            "7",
            "--seed",
            "4",
            "--out",
            str(out),
            "--workers",
            "1",
            "--no-progress",
        ],
    )
    assert result.exit_code == 0, result.output
    data = open_dataset(out)
    assert (
        data.grid_shape == (11, 15) and data.manifest["generator"]["params"]["decimation"] == 0.2 and data.manifest["seed"] == 4
    )
    info = runner.invoke(cli(), ["dataset", "info", str(out), "--verify"])
    assert info.exit_code == 0 and "grid-maze-v1" in info.output and "verified" in info.output
    as_json = runner.invoke(cli(), ["dataset", "info", str(out), "--json"])
    assert json.loads(as_json.output)["counts"]["maps"] == 7
    listed = runner.invoke(cli(), ["list", "--terrain"])
    assert all(g in listed.output for g in ("grid-rects-v1", "grid-vin-v1", "grid-maze-v1", "mars-synth-v1"))


@pytest.mark.parametrize(
    "arguments",
    [
        ["dataset", "build", "--preset", "nope", "--out", "{tmp}/a"],
        ["dataset", "build", "--generator", "grid-rect-v1", "--maps", "2", "--out", "{tmp}/b"],
        ["dataset", "build", "--generator", "grid-rects-v1", "--out", "{tmp}/c"],
        ["dataset", "build", "--generator", "grid-rects-v1", "--maps", "2", "--size", "12y", "--out", "{tmp}/d"],
        ["dataset", "build", "--generator", "grid-rects-v1", "--maps", "2", "--param", "colour=3", "--out", "{tmp}/e"],
        ["dataset", "build", "--generator", "mars-synth-v1", "--maps", "2", "--size", "50", "--out", "{tmp}/f"],
        ["dataset", "build", "--preset", "tiny-grid16", "--generator", "grid-rects-v1", "--out", "{tmp}/g"],
        ["dataset", "info", "{tmp}"],
    ],
)
def test_cli_errors_are_one_line_with_exit_code_2(tmp_path, arguments):
    result = CliRunner().invoke(cli(), [a.replace("{tmp}", str(tmp_path)) for a in arguments])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and "Usage:" not in result.output
    assert result.output.startswith("error: ") and len(result.output.strip().splitlines()) == 1, result.output


@pytest.fixture()
def shape_shifter():
    """A generator whose map size depends on the seed: a build must stop and clean up."""
    from terrain import Terrain
    from terrain.generators import _GENERATORS, register_generator

    @register_generator("test-shape-shifter-v1", "changes size with the seed (tests only)")
    def shifter(rng, size: int = 8):
        return Terrain(np.ones((size + int(rng.integers(2)), size)))

    yield "test-shape-shifter-v1"
    _GENERATORS.pop("test-shape-shifter-v1")


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_build_reports_the_map_and_leaves_nothing_behind(tmp_path, shape_shifter, workers):
    out = tmp_path / "broken"
    with pytest.raises(DatasetError, match=r"test-shape-shifter-v1 map \d+ has layout"):
        build_dataset(DatasetConfig(shape_shifter, maps=40), out, workers=workers)
    assert not out.exists()


def test_a_killed_build_leaves_no_dataset_and_the_next_build_starts_clean(tmp_path, monkeypatch):
    import learned.datasets as datasets

    out = tmp_path / "grid"
    stale = tmp_path / "grid.partial"  # what SIGKILL mid-build leaves behind: the build's marker and some arrays
    stale.mkdir()
    (stale / storage.BUILD_MARKER).write_text("12345\n")
    (stale / "cost.npy").write_bytes(b"half written")

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(datasets, "_run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        build_dataset(preset("tiny-grid16", maps=3), out, workers=1)
    assert not out.exists() and not stale.exists()
    monkeypatch.undo()
    stale.mkdir()
    (stale / storage.BUILD_MARKER).write_text("12345\n")
    (stale / "cost.npy").write_bytes(b"half written")
    data = build_dataset(preset("tiny-grid16", maps=3), out, workers=1)
    assert not stale.exists() and len(data) == 3
    data.verify()
