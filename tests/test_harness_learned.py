"""``compare run`` with a learned planner: tiny (untrained) VIN weights written here, run next to Dijkstra."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
from click.testing import CliRunner

import planners
from compare.cli.main import cli
from compare.suites.registry import get_suite


def _tiny_vin_weights(directory: Path) -> Path:
    import torch

    from learned.models import NetworkConfig
    from learned.networks import build_network
    from learned.weights import save_weights

    config = NetworkConfig("vin", image_channels=1, cell_px=1, vin_iterations=3, vin_hidden=8, vin_q_channels=4)
    torch.manual_seed(0)
    return save_weights(directory / "vin-tiny", build_network(config).state_dict(), "vin", config).tensors_path


def test_learned_planner_runs_in_workers_and_its_value_maps_are_stored(tmp_path: Path) -> None:
    weights = _tiny_vin_weights(tmp_path)
    out = tmp_path / "run"
    spec = f"vin:weights={weights},max_steps=64,dijkstra"
    result = CliRunner().invoke(cli, ["run", "--suite", "grid16-v1", "--maps", "2", "--planners", spec, "--device", "cpu",
                                      "--workers", "1", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    label = f"vin:max_steps=64,weights={weights}"  # --device is run context, not part of the label
    with sqlite3.connect(out / "results.sqlite") as db:
        runs = db.execute("SELECT r.status, r.device, r.init_s, r.map_index FROM runs r JOIN planners p ON p.id = r.planner_id"
                          " WHERE p.label = ?", (label,)).fetchall()  # fmt: skip
        assert runs and {r[0] for r in runs} == {"done"} and {r[1] for r in runs} == {"cpu"}
        assert max(r[2] for r in runs) > 0  # weights were loaded once, timed as initialisation
        statuses = db.execute(
            "SELECT x.status, x.success, x.valid FROM results x JOIN runs r ON r.id = x.run_id JOIN planners p ON"
            " p.id = r.planner_id WHERE p.label = ?", (label,),
        ).fetchall()  # fmt: skip
        assert {s for s, _, _ in statuses} <= {"solved", "collision", "loop", "step_limit"}
        assert all(ok == (s == "solved" and valid) for s, ok, valid in statuses)
        stored = db.execute(
            "SELECT r.map_index, v.dtype, v.shape_json, v.data FROM value_maps v JOIN runs r ON r.id = v.run_id"
            " JOIN planners p ON p.id = r.planner_id WHERE p.label = ? ORDER BY r.map_index", (label,),
        ).fetchall()  # fmt: skip
        goals = dict(((m, (r, c)) for m, r, c in db.execute("SELECT map_index, goal_row, goal_col FROM queries WHERE goal_index = 0")))
    assert [m for m, *_ in stored] == [0, 1]
    planner = planners.make("vin", weights=str(weights), device="cpu", max_steps=64)
    for map_index, dtype, shape, data in stored:
        values = np.frombuffer(data, dtype=dtype).reshape(json.loads(shape))
        world = get_suite("grid16-v1").terrain(map_index, 0)
        np.testing.assert_allclose(values, planner.value_map(world, goals[map_index]), rtol=1e-5, atol=1e-6)
    report = CliRunner().invoke(cli, ["report", str(out)])
    assert report.exit_code == 0, report.output
    assert (out / "figures" / "values_map0.png").exists()
    report_md = (out / "report.md").read_text()
    assert "illegal path %" in report_md and "collision %" not in report_md.split("Outcomes")[0]
    # The outcomes table: each planner's row holds the shares of the statuses its stored queries ended in.
    lines = [line for line in report_md.splitlines() if line.startswith("| planner | K | queries | solved %")]
    assert len(lines) == 1
    columns = [c.strip().removesuffix(" %") for c in lines[0].strip("|").split("|")][3:]
    row = next(line for line in report_md.splitlines()[report_md.splitlines().index(lines[0]) :] if line.startswith(f"| {label} |"))
    shares = [float(c) for c in row.strip("|").split("|")[3:]]
    counts = dict(zip(*np.unique([s for s, _, _ in statuses], return_counts=True)))
    expected = [100 * counts.get(status, 0) / len(statuses) for status in columns]
    np.testing.assert_allclose(shares, expected, atol=0.051)
