"""``movingai-crops-v1``: seeded, connected windows of real MovingAI maps, pinned by sha256, as a dataset family.

Independent references: the source map is read with ``read_map`` and sliced
here; connectivity is networkx's on a graph of the move rule built here
(8 neighbours, a diagonal only when both side cells are free); file hashes
come from hashlib.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from cli_checks import fails_with_one_line
from click.testing import CliRunner

import terrain
from compare.cli.main import cli
from compare.suites.dataset import DatasetSuite
from learned.datasets import PRESETS, open_dataset
from terrain import TerrainError
from terrain.generators import map_family
from terrain.movingai import read_map

DATA = Path(__file__).parent / "data" / "movingai"
DEN = DATA / "den312d.map"
CROPS = "movingai-crops-v1"


def largest_component(blocked: np.ndarray) -> int:
    """Cells in the largest set of free cells joined by legal moves (networkx, 8 neighbours, no corner cutting)."""
    free = ~blocked
    graph = nx.Graph()
    graph.add_nodes_from(map(tuple, np.argwhere(free).tolist()))
    h, w = free.shape
    for r, c in list(graph.nodes):
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w and free[rr, cc]):
                continue
            if dr and dc and not (free[r, cc] and free[rr, c]):
                continue
            graph.add_edge((r, c), (rr, cc))
    return max((len(part) for part in nx.connected_components(graph)), default=0)


def qualifies(blocked: np.ndarray, fraction: float, share: float) -> bool:
    largest = largest_component(blocked)
    return largest >= fraction * blocked.size and largest >= share * np.count_nonzero(~blocked)


def random_map(path: Path, shape: tuple[int, int], density: float, seed: int) -> Path:
    rows = np.where(np.random.default_rng(seed).random(shape) < density, "@", ".")
    body = "\n".join("".join(row) for row in rows)
    path.write_text(f"type octile\nheight {shape[0]}\nwidth {shape[1]}\nmap\n{body}\n")
    return path


@pytest.mark.parametrize("border", [True, False])
def test_a_crop_is_its_recorded_window_of_the_source_map(border: bool) -> None:
    source = read_map(DEN)
    for seed in (0, 1, 2):
        world = terrain.make(CROPS, seed=seed, source=str(DEN), border=border)
        r, c = world.spec["offset"]
        blocked = ~world.free
        assert world.shape == (64, 64) and world.image.shape == (1, 64, 64) and set(np.unique(world.cost)) <= {1.0, np.inf}
        if border:
            assert blocked[0].all() and blocked[-1].all() and blocked[:, 0].all() and blocked[:, -1].all()
            np.testing.assert_array_equal(blocked[1:-1, 1:-1], source[r : r + 62, c : c + 62])
        else:
            np.testing.assert_array_equal(blocked, source[r : r + 64, c : c + 64])
        assert world.spec["window"] == ([62, 62] if border else [64, 64])


def test_same_seed_same_crop_and_different_seeds_different_crops() -> None:
    first = terrain.make(CROPS, seed=7, source=str(DEN))
    again = terrain.make(CROPS, seed=7, source=str(DEN))
    assert np.array_equal(first.cost, again.cost) and first.spec == again.spec
    offsets = {tuple(terrain.make(CROPS, seed=s, source=str(DEN)).spec["offset"]) for s in range(8)}
    assert len(offsets) >= 5, offsets
    assert not np.array_equal(
        terrain.make(CROPS, seed=1, source=str(DEN)).cost, terrain.make(CROPS, seed=2, source=str(DEN)).cost
    )


def test_the_connectivity_rule_rejects_windows_and_every_crop_obeys_it() -> None:
    fraction, share = 0.46, 0.99  # strict enough that some of den312d's 80 windows fail it
    source = read_map(DEN)
    ok = {
        (r, c)
        for r in range(source.shape[0] - 61)
        for c in range(source.shape[1] - 61)
        if qualifies(np.pad(source[r : r + 62, c : c + 62], 1, constant_values=True), fraction, share)
    }
    assert 0 < len(ok) < 80, len(ok)
    for seed in range(6):
        world = terrain.make(CROPS, seed=seed, source=str(DEN), min_region_fraction=fraction, min_region_share=share)
        assert tuple(world.spec["offset"]) in ok
        assert qualifies(~world.free, fraction, share)
        assert world.spec["region_fraction"] == pytest.approx(largest_component(~world.free) / 4096, abs=1e-6)


def test_the_spec_records_name_hash_and_offset_and_rebuilds_elsewhere(tmp_path: Path) -> None:
    world = terrain.make(CROPS, seed=3, source=str(DEN))
    digest = hashlib.sha256(DEN.read_bytes()).hexdigest()
    assert world.spec["source"] == {"file": "den312d.map", "sha256": digest, "shape": [81, 65]}
    assert world.spec["params"]["files"] == {"den312d.map": digest} and world.spec["family"] == "den312d"
    assert len(world.spec["offset"]) == 2 and json.loads(json.dumps(world.spec)) == world.spec
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.copy(DEN, moved / "den312d.map")
    random_map(moved / "other.map", (70, 70), 0.1, seed=0)  # an unpinned file beside it is not used
    params = {**world.spec["params"], "source": str(moved)}
    rebuilt = terrain.make(CROPS, seed=world.spec["seed"], **params)
    assert np.array_equal(rebuilt.cost, world.cost) and rebuilt.spec["offset"] == world.spec["offset"]


def test_a_changed_or_reencoded_file_is_refused(tmp_path: Path) -> None:
    copy = tmp_path / "den312d.map"
    shutil.copy(DEN, copy)
    params = terrain.make(CROPS, seed=0, source=str(copy)).spec["params"]
    copy.write_bytes(DEN.read_bytes().replace(b"\n", b"\r\n"))  # the same map, other bytes
    with pytest.raises(TerrainError, match=r"den312d.map: its sha256 is .* not the pinned .*line endings"):
        terrain.make(CROPS, seed=0, **params)
    copy.unlink()
    with pytest.raises(TerrainError, match="no such MovingAI .map file or directory"):
        terrain.make(CROPS, seed=0, **params)


def test_several_maps_label_each_crop_with_its_source_without_reading_it(tmp_path: Path) -> None:
    shutil.copy(DEN, tmp_path / "den312d.map")
    random_map(tmp_path / "field.map", (70, 90), 0.15, seed=1)
    sources = {}
    for seed in range(12):
        world = terrain.make(CROPS, seed=seed, source=str(tmp_path))
        sources[seed] = world.spec["source"]["file"]
        assert map_family(CROPS, world.spec["params"], seed) == world.spec["family"] == Path(sources[seed]).stem
    assert set(sources.values()) == {"den312d.map", "field.map"}
    assert map_family("grid-rects-v1", {"size": 64}, 0) == "grid-rects-v1"


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({}, "needs source=PATH"),
        ({"source": "no/such/dir"}, "no/such/dir: no such MovingAI .map file or directory"),
        ({"source": str(DEN), "size": 100}, "81x65 cells, smaller than the 98x98 window"),
        ({"source": str(DEN), "min_region_fraction": 0.9}, "none of its 80 window positions"),
        ({"source": str(DATA), "files": ["den312d.map", "maze.map"]}, "has no maze.map"),
        ({"source": str(DEN), "files": {"den312d.map": "abc"}}, "64 lowercase hex digits"),
        ({"source": str(DEN), "min_region_share": 0.0}, "min_region_share must be a number in (0, 1]"),
        ({"source": str(DEN), "tries": 0}, "tries must be a positive integer"),
        ({"source": str(DEN), "size": 2}, "at least 3x3"),
    ],
)
def test_bad_parameters_and_maps_name_the_problem(params: dict, message: str) -> None:
    with pytest.raises(TerrainError, match=message.replace("(", r"\(")):
        terrain.make(CROPS, seed=0, **params)


def test_a_directory_without_maps_is_refused(tmp_path: Path) -> None:
    with pytest.raises(TerrainError, match="a directory without .map files"):
        terrain.make(CROPS, seed=0, source=str(tmp_path))


def test_the_preset_pins_the_benchmark_file() -> None:
    config = PRESETS["movingai64"]
    assert config.generator == CROPS and config.params["size"] == 64
    assert config.params["files"]["den312d.map"] == hashlib.sha256(DEN.read_bytes()).hexdigest()


def test_a_dataset_built_through_the_cli_is_pinned_and_reports_families(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    shutil.copy(DEN, maps / "den312d.map")
    random_map(maps / "field.map", (70, 90), 0.15, seed=1)
    out = tmp_path / "crops"
    args = ["dataset", "build", "--generator", CROPS, "--param", f"source={maps}", "--maps", "14", "--starts-per-goal", "2",
            "--workers", "1", "--no-progress", "--out", str(out)]  # fmt: skip
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    data = open_dataset(out)
    params = data.manifest["generator"]["params"]
    assert params["files"] == {
        name: hashlib.sha256((maps / name).read_bytes()).hexdigest() for name in ("den312d.map", "field.map")
    }
    suite = DatasetSuite(out)
    for index, map_index in enumerate(suite.map_indices):
        rebuilt = data.regenerate(int(map_index))
        assert np.array_equal(rebuilt.cost, data[int(map_index)].terrain.cost)
        assert suite.family_of(index) == rebuilt.spec["family"]


def test_cli_errors_are_one_line(tmp_path: Path) -> None:
    base = ["dataset", "build", "--generator", CROPS, "--maps", "2", "--workers", "1", "--no-progress"]
    fails_with_one_line([*base, "--param", "source=no/such.map", "--out", str(tmp_path / "a")], "no/such.map", "no such")
    fails_with_one_line([*base, "--param", f"source={DEN}", "--size", "90", "--out", str(tmp_path / "b")], "smaller than")
    fails_with_one_line([*base, "--param", f"source={DEN}", "--param", "min_region_fraction=0.9", "--out", str(tmp_path / "c")],
                        "none of its", "min_region_fraction")  # fmt: skip
    assert not any(tmp_path.iterdir())
