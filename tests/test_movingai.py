"""MovingAI maps and scenarios: the format's corner cases, and a real benchmark map's optima against its file.

The scenario file's optimal lengths were computed by the benchmark's
authors, not here: every exact optimum of ours must agree with them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import terrain
from planners.dijkstra import cost_to_go
from terrain import TerrainFileError
from terrain.movingai import agrees_with_file, check_scenarios, load_movingai, read_scenarios

DATA = Path(__file__).parent / "data" / "movingai"
SMALL_MAP = "type octile\nheight 3\nwidth 4\nmap\n.G@T\nS.OW\n....\n"


def _write(tmp_path: Path, name: str, text: str, newline: str = "\n") -> Path:
    path = tmp_path / name
    path.write_bytes(text.replace("\n", newline).encode())
    return path


def test_a_map_reads_height_first_with_every_terrain_character(tmp_path: Path) -> None:
    world = load_movingai(_write(tmp_path, "small.map", SMALL_MAP))
    assert world.shape == (3, 4)
    assert world.free.tolist() == [[True, True, False, False], [True, True, False, False], [True, True, True, True]]
    assert set(np.unique(world.cost[world.free])) == {1.0}
    assert world.spec["loader"] == "movingai" and world.spec["file"] == "small.map"


def test_crlf_line_endings_read_as_lf(tmp_path: Path) -> None:
    lf = load_movingai(_write(tmp_path, "lf.map", SMALL_MAP))
    crlf = load_movingai(_write(tmp_path, "crlf.map", SMALL_MAP, newline="\r\n"))
    assert np.array_equal(lf.cost, crlf.cost)
    padded = "\n".join(line + (" \t" if i >= 4 else "") for i, line in enumerate(SMALL_MAP.splitlines()))  # blanks after map rows
    assert np.array_equal(lf.cost, load_movingai(_write(tmp_path, "padded.map", padded, newline="\r\n")).cost)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("type tile\nheight 3\nwidth 4\nmap\n", "line 1: expected 'type octile'"),
        ("type octile\nwidth 4\nheight 3\nmap\n", "line 2: expected 'height N'"),
        ("type octile\nheight 3\nwidth 0\nmap\n....\n", "line 3: expected 'width N' with N >= 1"),
        ("type octile\nheight 3\nwidth 4\nmaps\n", "line 4: expected 'map'"),
        ("type octile\nheight 3\nwidth 4\nmap\n....\n...\n....\n", "line 6: 3 characters; the header says width 4"),
        ("type octile\nheight 3\nwidth 4\nmap\n....\n..x.\n....\n", "line 6: unknown terrain character 'x'"),
        ("type octile\nheight 3\nwidth 4\nmap\n....\n....\n", "has 2 map rows; its header says height 3"),
        ("type octile\nheight 2\nwidth 4\nmap\n....\n....\n....\n", "line 7: text after the 2 map rows"),
        ("type octile\nheight 1\nwidth 2\nmap\n@T\n", "has no passable cell"),
        ("type octile\nheight 100000\nwidth 100000\nmap\n", "more than the limit"),
    ],
)
def test_malformed_maps_name_the_line(tmp_path: Path, text: str, expected: str) -> None:
    with pytest.raises(TerrainFileError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        load_movingai(_write(tmp_path, "bad.map", text))


def test_scenarios_read_x_as_the_column_and_width_first(tmp_path: Path) -> None:
    scen = _write(
        tmp_path, "small.map.scen", "version 1\n0\tsmall.map\t4\t3\t0\t2\t3\t2\t3.00000000\n1\tsmall.map\t4\t3\t1\t1\t1\t1\t0\n"
    )
    scenarios = read_scenarios(scen)
    assert scenarios.shape == (3, 4) and scenarios.map_name == "small.map" and len(scenarios) == 2
    assert scenarios.starts.tolist() == [[2, 0], [1, 1]] and scenarios.goals.tolist() == [[2, 3], [1, 1]]
    assert scenarios.optimal.tolist() == [3.0, 0.0] and scenarios.buckets.tolist() == [0, 1]
    check_scenarios(load_movingai(_write(tmp_path, "small.map", SMALL_MAP)), scenarios)
    assert len(scenarios.select(scenarios.buckets >= 1)) == 1


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("version 2\n", "line 1: expected 'version 1'"),
        ("version 1\n0\tsmall.map\t4\t3\t0\t2\t3\t2\n", "line 2: 8 fields; a problem has 9"),
        ("version 1\n0\tsmall.map\t4\t3\t0\t2\t3.5\t2\t3\n", "line 2: bucket, sizes and coordinates must be integers"),
        ("version 1\n0\tsmall.map\t4\t3\t4\t2\t3\t2\t3\n", "line 2: start (4, 2) is outside the 4x3 map"),
        ("version 1\n0\tsmall.map\t4\t3\t0\t2\t3\t2\tnan\n", "line 2: sizes must be >= 1, the bucket and the length >= 0"),
        ("version 1\n0\ta.map\t4\t3\t0\t2\t3\t2\t3\n0\tb.map\t4\t3\t0\t2\t3\t2\t3\n", "mixes maps or map sizes"),
        ("version 1\n\n", "holds no problem"),
    ],
)
def test_malformed_scenarios_name_the_line(tmp_path: Path, text: str, expected: str) -> None:
    with pytest.raises(TerrainFileError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        read_scenarios(_write(tmp_path, "bad.map.scen", text))


def test_scenarios_for_another_map_are_refused(tmp_path: Path) -> None:
    world = load_movingai(_write(tmp_path, "small.map", SMALL_MAP))
    wrong_size = read_scenarios(_write(tmp_path, "a.scen", "version 1\n0\tsmall.map\t5\t3\t0\t2\t3\t2\t3\n"))
    with pytest.raises(TerrainFileError, match="is for a 3x5 map"):
        check_scenarios(world, wrong_size)
    on_a_wall = read_scenarios(_write(tmp_path, "b.scen", "version 1\n0\tsmall.map\t4\t3\t2\t0\t3\t2\t3\n"))
    with pytest.raises(TerrainFileError, match=r"problem 1: start \(x 2, y 0\) is a blocked cell"):
        check_scenarios(world, on_a_wall)


def test_every_optimum_of_a_real_benchmark_map_agrees_with_its_scenario_file() -> None:
    world = terrain.load_movingai(DATA / "den312d.map")
    scenarios = terrain.read_scenarios(DATA / "den312d.map.scen")
    check_scenarios(world, scenarios)
    assert world.shape == (81, 65) and len(scenarios) == 290
    optimum = np.empty(len(scenarios))
    for goal in np.unique(scenarios.goals, axis=0):
        chosen = np.flatnonzero((scenarios.goals == goal).all(axis=1))
        field = cost_to_go(world, (int(goal[0]), int(goal[1])))
        optimum[chosen] = field.cost[scenarios.starts[chosen, 0], scenarios.starts[chosen, 1]]
    assert agrees_with_file(optimum, scenarios.optimal).all()
    assert not agrees_with_file(optimum + 1e-6, scenarios.optimal).all()  # the tolerance is not vacuous


def test_the_files_sqrt2_explains_long_paths_but_not_a_wrong_length() -> None:
    diagonals, straights = 323, 289  # a long Berlin_0_512 problem: its file says 745.79098053
    exact = straights + diagonals * np.sqrt(2.0)
    assert round(exact, 8) != 745.79098053 and agrees_with_file(exact, 745.79098053)
    assert not agrees_with_file(exact, 745.79098053 - 1e-6)
    assert not agrees_with_file(np.inf, 745.79098053)  # an unreachable goal is a data error, not a match
