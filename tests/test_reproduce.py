"""``compare reproduce paper --scale tiny``: every artefact, sane numbers, and resumption that redoes nothing."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from compare.cli.main import cli
from compare.reproduce import MODELS, PAPER_TABLE, SCALES, STEP_LOG, SUITES, ReproduceError, reproduce, table_markdown

PNG = b"\x89PNG\r\n\x1a\n"
ARTEFACTS = (
    "table.md",
    "figures/curves-grid.png",
    "figures/curves-mars.png",
    "figures/paths-mars.png",
    "figures/value-maps-mars.png",
)


def _invoke(out: Path) -> str:
    result = CliRunner().invoke(
        cli, ["reproduce", "paper", "--scale", "tiny", "--out", str(out), "--workers", "2", "--no-progress"]
    )
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("reproduce") / "tiny"
    return out, _invoke(out)


def test_scales_follow_the_paper_protocol():
    full = SCALES["full"]
    assert (full.grid_maps, full.mars_maps, full.epochs, full.vin_iterations) == (10_000, 10_000, 100, 80)
    assert (full.grid_preset, full.mars_preset) == ("paper-grid64", "paper-mars128")
    small = SCALES["small"]
    assert (small.grid_preset, small.mars_preset, small.vin_iterations) == ("paper-grid64", "paper-mars128", 80)
    assert small.grid_maps < full.grid_maps and small.epochs < full.epochs
    assert SCALES["tiny"].epochs == 1


def test_every_artefact_is_written(tiny):
    out, output = tiny
    for name in ARTEFACTS:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == PNG, name
    assert "0 already done" in output
    for suite in ("grid", "mars"):
        for model in MODELS:
            assert (out / "runs" / suite / model / "weights.safetensors").is_file()
            history = json.loads((out / "runs" / suite / model / "metrics.json").read_text())
            assert [row["epoch"] for row in history] == [1]


def test_table_holds_our_scores_beside_the_papers(tiny):
    out, _ = tiny
    table = (out / "table.md").read_text()
    for suite in PAPER_TABLE.values():
        for values in suite.values():
            for value in values.values():
                assert f"({value:.1f} " in table
    for suite in ("grid", "mars"):
        for model in MODELS:
            scores = json.loads((out / "eval" / suite / f"{model}.json").read_text())
            for split in ("train", "test"):
                for key in ("accuracy", "strict_accuracy", "success", "optimal"):
                    assert 0.0 <= scores[split][key] <= 1.0
                # strict accuracy can only be lower: the canonical label is one of the optimal actions
                assert scores[split]["strict_accuracy"] <= scores[split]["accuracy"] + 1e-12
                assert scores[split]["optimal"] <= scores[split]["success"] + 1e-12
            assert f"{100 * scores['test']['accuracy']:.1f} %" in table
            assert scores["epoch_seconds"] > 0


def test_the_table_names_a_network_whose_training_collapsed(tiny):
    out, _ = tiny
    scores = {suite: {m: json.loads((out / "eval" / suite / f"{m}.json").read_text()) for m in MODELS} for suite in SUITES}
    assert all(scores[s][m]["collapsed"] is not None for s in scores for m in MODELS)  # every run recorded its flag
    healthy = {s: {m: {**row, "collapsed": False} for m, row in rows.items()} for s, rows in scores.items()}
    assert "Collapsed" not in table_markdown(SCALES["tiny"], healthy)
    healthy["grid"]["dcnn"]["collapsed"] = True
    assert "**Collapsed**: DCNN (grid maps)" in table_markdown(SCALES["tiny"], healthy)


def test_every_planner_is_recorded_in_the_harness_store_on_the_test_queries(tiny):
    import sqlite3
    from contextlib import closing

    from compare.reproduce import CLASSICAL
    from compare.suites.dataset import DatasetSuite

    out, _ = tiny
    table = (out / "table.md").read_text()
    for key in ("grid-oracle", "mars-oracle", "mars-perceived"):
        summary = json.loads((out / "harness" / key / "summary.json").read_text())
        assert list(summary["planners"]) == [*CLASSICAL, *MODELS]
        # closed at once: an open reader leaves WAL files that vanish later, under the next test's feet
        with closing(sqlite3.connect(out / "harness" / key / "results.sqlite")) as db:
            labels = {row[0] for row in db.execute("SELECT label FROM planners")}
            queries = db.execute("SELECT COUNT(*) FROM queries").fetchone()[0]
            not_done = db.execute("SELECT COUNT(*) FROM runs WHERE status != 'done'").fetchone()[0]
        assert labels == set(summary["planners"])
        suite = DatasetSuite(out / "datasets" / key.split("-")[0])
        assert queries == suite.max_maps * suite.goals_per_map * suite.max_rovers
        assert not_done == 0
        if key.endswith("oracle"):  # the classical reference: exact on the true map
            for name in CLASSICAL:
                assert summary["planners"][name]["success_rate"] == summary["planners"][name]["optimal_rate"] == 1.0
        assert f"`harness/{key}/`" in table
    assert re.search(r"\| Martian images \| perceived \| astar \|", table)


def test_second_invocation_redoes_nothing(tiny):
    out, _ = tiny
    log_before = (out / STEP_LOG).read_text()
    times = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != STEP_LOG}
    output = _invoke(out)
    assert re.search(r"^0 steps run, 34 already done", output, re.M), output
    assert (out / STEP_LOG).read_text() == log_before
    assert {p: p.stat().st_mtime_ns for p in times} == times


def test_the_papers_networks_train_first_on_each_dataset(tiny):
    """A reproduction cut short has the paper's own comparison before the variants it does not report."""
    out, _ = tiny
    steps = list(json.loads((out / STEP_LOG).read_text()))  # in the order they finished
    for suite in SUITES:
        trained = [name.rsplit("/", 1)[1] for name in steps if name.startswith(f"train/{suite}/")]
        assert sorted(trained) == sorted(MODELS) and set(trained[: len(PAPER_TABLE[suite])]) == set(PAPER_TABLE[suite])


def test_an_interrupted_run_continues_with_the_missing_steps_only(tiny):
    out, _ = tiny
    # as if killed after training dbcnn on Mars: its scores, the Mars figures and the table are missing
    log = json.loads((out / STEP_LOG).read_text())
    lost = ["eval/mars/dbcnn", "figure/curves-mars", "figure/paths-mars", "figure/value-maps-mars", "table"]
    for name in lost:
        Path(log[name]["artefact"]).unlink()
    weights = out / "runs" / "mars" / "dbcnn" / "weights.safetensors"
    before = weights.stat().st_mtime_ns
    outcome = reproduce("tiny", out, workers=1)
    assert sorted(outcome.ran) == sorted(lost)
    assert weights.stat().st_mtime_ns == before
    assert all((out / name).is_file() for name in ARTEFACTS)


def test_a_stale_partial_dataset_is_rebuilt(tmp_path):
    from compare.reproduce import build_dataset_step
    from learned.datasets import open_dataset
    from learned.storage import BUILD_MARKER

    target = tmp_path / "grid"
    scratch = tmp_path / "grid.partial"  # what a build killed mid-way leaves: its marker and some arrays
    scratch.mkdir()
    (scratch / BUILD_MARKER).write_text("12345\n")
    (scratch / "cost.npy").write_bytes(b"half written")
    build_dataset_step(SCALES["tiny"], "grid", target, workers=1)
    assert not scratch.exists()
    data = open_dataset(target)
    assert len(data) == SCALES["tiny"].grid_maps
    data.verify()
    assert np.all(np.isin(data.array("split"), (0, 1)))
    # a complete dataset left by a run killed before it logged the step is reused, not rebuilt
    before = (target / "manifest.json").stat().st_mtime_ns
    build_dataset_step(SCALES["tiny"], "grid", target, workers=1)
    assert (target / "manifest.json").stat().st_mtime_ns == before


def test_another_scale_in_the_same_directory_is_refused(tiny):
    out, _ = tiny
    with pytest.raises(ReproduceError, match="another scale"):
        reproduce("small", out)
    result = CliRunner().invoke(cli, ["reproduce", "paper", "--scale", "small", "--out", str(out)])
    assert result.exit_code == 2 and "another scale" in result.output
