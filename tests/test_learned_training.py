"""Training: the tie-aware loss, learning on a tiny dataset, bit-for-bit resume, and the ``compare train`` command."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from safetensors.torch import load_file

from compare.cli.main import cli
from learned.checkpoint import checkpoint_network, read_checkpoint
from learned.datasets import DatasetConfig, build_dataset, open_dataset, preset
from learned.precision import PrecisionError, resolve_precision
from learned.training import TrainConfig, TrainingError, collapsed, fit, optimal_bits, tie_loss, train
from learned.trainset import from_dataset, held_out_split, training_splits

TIME_FIELDS = ("epoch_seconds", "eval_seconds")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    directory = tmp_path_factory.mktemp("data") / "tiny-grid16"
    dataset = build_dataset(preset("tiny-grid16"), directory, workers=1, preset_name="tiny-grid16")
    return directory, from_dataset(dataset, "train"), from_dataset(dataset, "test")


def test_tie_loss_is_minus_log_of_the_optimal_set_probability():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(2, 8, 3, 4)).astype(np.float32)
    masks = rng.integers(0, 256, size=(2, 3, 4)).astype(np.uint8)
    masks[0, 0, 0] = 0  # an unlabelled cell
    cells = masks != 0
    expected = []
    for b, r, c in zip(*np.nonzero(cells)):
        p = np.exp(q[b, :, r, c] - q[b, :, r, c].max())
        p /= p.sum()
        expected.append(-np.log(sum(p[a] for a in range(8) if masks[b, r, c] >> a & 1)))
    loss = tie_loss(torch.from_numpy(q), torch.from_numpy(optimal_bits(masks)), torch.from_numpy(cells))
    assert float(loss) == pytest.approx(np.mean(expected), rel=1e-5)
    q_t = torch.from_numpy(q).requires_grad_()
    tie_loss(q_t, torch.from_numpy(optimal_bits(masks)), torch.from_numpy(cells)).backward()
    assert torch.isfinite(q_t.grad).all() and q_t.grad[0, :, 0, 0].abs().sum() == 0  # no gradient from unlabelled cells


def _chance(data) -> float:
    """Accuracy of a uniformly random action: mean fraction of optimal actions over labelled cells."""
    masks = data.action_mask[data.action_mask != 0]
    return float(np.mean(np.unpackbits(masks[:, None], axis=1).sum(axis=1) / 8))


def test_tiny_dataset_trains_well_above_chance(tiny, tmp_path):
    _, train_set, test_set = tiny
    config = TrainConfig("dbcnn-coord", epochs=12, batch_size=8, lr=3e-3, threads=1, eval_maps=64)
    sidecar = fit(config, train_set, test_set, tmp_path / "run", plot=False)
    chance = _chance(train_set)
    first, last = json.loads((tmp_path / "run" / "metrics.json").read_text())[0], sidecar["metrics"]
    assert last["loss"] < first["loss"]
    assert last["train_accuracy"] > chance + 0.3, (chance, last)
    assert last["test_accuracy"] > chance + 0.2, (chance, last)
    assert last["train_success"] > 0.3
    assert sidecar["training"]["collapsed"] is False and last["modal_action_share"] < 0.5  # a learning run is not flagged


class _Interrupt(Exception):
    pass


def _killed(*args, **kwargs):
    raise _Interrupt


def test_resume_after_interruption_continues_the_same_run(tiny, tmp_path):
    _, train_set, test_set = tiny
    config = TrainConfig("resnet", epochs=3, batch_size=16, lr=2e-3, threads=1, eval_maps=8)
    whole = fit(config, train_set, test_set, tmp_path / "whole", plot=False)

    def stop(epoch, batch, batches):
        if epoch == 1 and batch == 2:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        fit(config, train_set, test_set, tmp_path / "cut", plot=False, callback=stop)
    assert json.loads((tmp_path / "cut" / "checkpoint.json").read_text())["epoch"] == 1
    with pytest.raises(TrainingError, match="already holds a run"):
        fit(config, train_set, test_set, tmp_path / "cut", plot=False)
    resumed = fit(config, train_set, test_set, tmp_path / "cut", resume=True, plot=False)

    a, b = load_file(tmp_path / "whole" / "weights.safetensors"), load_file(tmp_path / "cut" / "weights.safetensors")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    strip = lambda row: {k: v for k, v in row.items() if k not in TIME_FIELDS}  # noqa: E731
    history_a = json.loads((tmp_path / "whole" / "metrics.json").read_text())
    history_b = json.loads((tmp_path / "cut" / "metrics.json").read_text())
    assert [strip(r) for r in history_a] == [strip(r) for r in history_b]
    assert strip(whole["metrics"]) == strip(resumed["metrics"])

    changed = TrainConfig("resnet", epochs=4, batch_size=16, lr=1e-3, threads=1, eval_maps=8)
    with pytest.raises(TrainingError, match="another run"):
        fit(changed, train_set, test_set, tmp_path / "cut", resume=True, plot=False)


def test_resume_needs_a_checkpoint(tiny, tmp_path):
    _, train_set, test_set = tiny
    from learned.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="no checkpoint"):
        fit(TrainConfig("dcnn", epochs=1), train_set, test_set, tmp_path / "empty", resume=True)



@pytest.mark.parametrize("killed_in", ["writing the JSON", "deleting the old tensors"])
def test_a_checkpoint_save_killed_midway_leaves_a_complete_checkpoint(tmp_path, monkeypatch, killed_in):
    """No rename replaces two files at once: whichever step a kill interrupts, the JSON names whole tensors."""
    from learned import atomic, checkpoint
    from learned.models import model_config
    from learned.networks import build_network

    network = build_network(model_config("dcnn", 1, 1))
    optimizer = torch.optim.Adam(network.parameters())
    checkpoint.save_checkpoint(tmp_path, network, optimizer, {"epoch": 1})
    with torch.no_grad():
        next(network.parameters()).add_(1.0)
    if killed_in == "writing the JSON":
        monkeypatch.setattr(atomic, "write_json", _killed)
    else:
        monkeypatch.setattr(type(tmp_path), "unlink", _killed)
    with pytest.raises(_Interrupt):
        checkpoint.save_checkpoint(tmp_path, network, optimizer, {"epoch": 2})
    monkeypatch.undo()
    tensors, document = checkpoint.read_checkpoint(tmp_path)  # would raise on a hash mismatch
    saved = checkpoint.tensors_under(tensors, "model")
    expected = 1 if killed_in == "writing the JSON" else 2
    assert document["epoch"] == expected
    assert all(torch.equal(saved[k], v) for k, v in network.state_dict().items()) == (expected == 2)
    (tmp_path / "checkpoint-kept-by-hand.safetensors").write_bytes(b"a user's file")
    (tmp_path / f".{checkpoint.tensors_name('f' * 64)[:-12]}.tmp.safetensors").write_bytes(b"a killed save's scratch")
    checkpoint.save_checkpoint(tmp_path, network, optimizer, {"epoch": 3})  # the next save leaves one tensor file of its own
    kept = checkpoint.tensors_name(checkpoint.read_checkpoint(tmp_path)[1]["sha256"])
    assert sorted(p.name for p in tmp_path.glob("*.safetensors")) == sorted([kept, "checkpoint-kept-by-hand.safetensors"])
    assert not list(tmp_path.glob(".*"))


def test_a_checkpoint_of_the_first_format_still_resumes(tiny, tmp_path):
    """Format 1 kept its tensors in checkpoint.safetensors, which its JSON did not name."""
    from learned import checkpoint

    _, train_set, test_set = tiny
    config = TrainConfig("dcnn", epochs=2, batch_size=16, threads=1, eval_maps=4)
    whole = fit(config, train_set, test_set, tmp_path / "whole", plot=False)
    fit(replace(config, epochs=1), train_set, test_set, tmp_path / "old", plot=False)
    state = json.loads((tmp_path / "old" / checkpoint.STATE).read_text())
    (tmp_path / "old" / checkpoint.tensors_name(state["sha256"])).rename(tmp_path / "old" / checkpoint.LEGACY_TENSORS)
    state["format_version"] = 1
    (tmp_path / "old" / checkpoint.STATE).write_text(json.dumps(state))
    resumed = fit(config, train_set, test_set, tmp_path / "old", resume=True, plot=False)
    strip = lambda row: {k: v for k, v in row.items() if k not in TIME_FIELDS}  # noqa: E731
    assert strip(resumed["metrics"]) == strip(whole["metrics"])
    assert not (tmp_path / "old" / checkpoint.LEGACY_TENSORS).exists()  # the new save replaced it

def _compare_train(directory, out, model: str, *options: str, eval_maps: int = 4):
    """``compare train`` on one thread without progress bars; returns (its arguments before those, the result)."""
    args = ["train", "--model", model, "--dataset", str(directory), "--out", str(out), *options]
    result = CliRunner().invoke(cli, [*args, "--threads", "1", "--eval-maps", str(eval_maps), "--no-progress"])
    assert result.exit_code == 0, result.output
    return args, result


def test_compare_train_writes_metrics_plot_and_weights(tiny, tmp_path):
    directory, _, _ = tiny
    out = tmp_path / "cli-run"
    args, _ = _compare_train(directory, out, "vin", "--epochs", "1", "--vin-iterations", "8")
    for name in ("metrics.csv", "metrics.json", "metrics.png", "weights.safetensors", "weights.json", "checkpoint.json"):
        assert (out / name).is_file(), name
    assert (out / "metrics.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sidecar = json.loads((out / "weights.json").read_text())
    assert sidecar["model"] == "vin" and sidecar["network"]["vin_iterations"] == 8
    assert sidecar["training"]["command"].startswith("compare train --model vin")
    assert sidecar["dataset"]["id"] == "tiny-grid16" and len(sidecar["dataset"]["sha256"]) == 64
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"epoch_seconds", "loss", "train_accuracy", "test_accuracy", "train_success", "test_success"} <= set(header)

    again = CliRunner().invoke(cli, args)
    assert again.exit_code == 2 and "--resume" in again.output
    missing = CliRunner().invoke(
        cli, ["train", "--model", "vin", "--dataset", str(tmp_path / "nope"), "--out", str(tmp_path / "x")]
    )
    assert missing.exit_code == 2 and "no such dataset directory" in missing.output


def test_training_reports_each_epochs_steps_then_its_scores(tiny, tmp_path):
    _, train_set, test_set = tiny
    reports = []
    config = TrainConfig("dcnn", epochs=2, batch_size=32, threads=1, eval_maps=2)
    fit(config, train_set, test_set, tmp_path / "r", plot=False, progress=lambda *report: reports.append(report))
    assert [label for label, *_ in reports][:: len(reports) - 1] == ["dcnn epoch 1/2", "dcnn epoch 2/2"]
    first = [report for report in reports if report[0] == "dcnn epoch 1/2"]
    batches = first[0][2]
    assert [done for _, done, _, _ in first] == [0, *range(1, batches + 1), batches, batches]
    assert first[1][3].startswith("loss ") and first[-2][3].endswith("evaluating") and "test success" in first[-1][3]


def test_train_reads_the_dataset_splits(tiny, tmp_path):
    directory, train_set, test_set = tiny
    sidecar = train(
        TrainConfig("dcnn", epochs=1, max_maps=5, eval_maps=2, threads=1), directory, tmp_path / "r", plot=False
    )
    # of the first 5 training maps, round(0.1 * 5) -> at least 1 is held out for validation
    assert sidecar["dataset"]["maps"] == 4 and sidecar["dataset"]["split"] == "train"
    assert sidecar["validation_dataset"]["maps"] == 1 and sidecar["validation_dataset"]["split"] == "validation"
    assert sidecar["test_dataset"]["maps"] == test_set.source["maps"] == 6  # 1/7 of the 42 maps
    assert len(train_set) == 36 * 2  # two goals per map


def test_validation_maps_are_whole_training_maps_never_trained_on(tiny):
    directory, train_set, _ = tiny
    splits = training_splits(open_dataset(directory), validation=0.25)
    fitted, held_out = splits["train"], splits["validation"]
    assert held_out.source["maps"] == 9 and fitted.source["maps"] == 27  # round(0.25 * 36)
    assert len(fitted) + len(held_out) == len(train_set)
    fitted_maps = {image.tobytes() for image in fitted.images}
    assert not any(image.tobytes() in fitted_maps for image in held_out.images)
    assert "validation" not in training_splits(open_dataset(directory), validation=0.0)
    alone = held_out_split(open_dataset(directory), "validation", 0.25)  # the same maps, without loading the others
    assert np.array_equal(alone.images, held_out.images) and np.array_equal(alone.goals, held_out.goals)
    assert np.array_equal(held_out_split(open_dataset(directory), "test").images, splits["test"].images)
    fewer = training_splits(open_dataset(directory), validation=0.25, max_maps=20)["validation"]
    assert fewer.source["maps"] == 5 and not np.array_equal(fewer.images[:1], held_out.images[:1])
    assert np.array_equal(held_out_split(open_dataset(directory), "validation", 0.25, max_maps=20).images, fewer.images)
    with pytest.raises(ValueError, match="held-out split"):
        held_out_split(open_dataset(directory), "train")


def test_first_map_leaves_out_every_map_a_smaller_dataset_of_the_same_seed_made(tiny, tmp_path):
    directory, _, _ = tiny
    bigger = open_dataset(directory)
    smaller = build_dataset(replace(preset("tiny-grid16"), maps=20), tmp_path / "smaller", workers=1)
    seen = {image.tobytes() for split in ("train", "test") for image in from_dataset(smaller, split).images}
    test_maps = bigger.indices("test")
    assert (test_maps < 20).any() and (test_maps >= 20).any()
    everything = from_dataset(bigger, "test")
    later = from_dataset(bigger, "test", first_map=20)
    assert len(later) < len(everything)
    assert not seen & {image.tobytes() for image in later.images}
    assert len({image.tobytes() for image in everything.images} - seen) == len({image.tobytes() for image in later.images})


def test_patience_stops_a_flat_run_and_keeps_the_best_validation_epoch(tiny, tmp_path):
    directory, _, _ = tiny
    # a learning rate this small leaves validation accuracy flat, so patience 2 ends the run after epoch 3
    config = TrainConfig("dcnn", epochs=8, lr=1e-9, l2=0.0, batch_size=32, threads=1, eval_maps=2, patience=2)
    sidecar = train(config, directory, tmp_path / "flat", plot=False)
    history = json.loads((tmp_path / "flat" / "metrics.json").read_text())
    scores = [row["validation_accuracy"] for row in history]
    assert len(history) == 3 and sidecar["training"]["stopped_by"] == "patience"
    assert max(scores) - scores[0] < 0.002
    assert sidecar["training"]["weights_epoch"] == scores.index(max(scores)) + 1
    assert sidecar["metrics"] == history[sidecar["training"]["weights_epoch"] - 1]
    again = train(config, directory, tmp_path / "flat", resume=True, plot=False)  # a stopped run stays stopped
    assert again["training"]["epochs_done"] == 3

    learning = TrainConfig("dcnn", epochs=3, lr=3e-3, batch_size=8, threads=1, eval_maps=2, patience=50)
    assert train(learning, directory, tmp_path / "learns", plot=False)["training"]["stopped_by"] == "epochs"


def test_modal_action_share_counts_the_most_common_action_over_labelled_cells():
    from collections import Counter

    from learned.policy_scores import modal_action_share

    rng = np.random.default_rng(3)
    actions = rng.integers(-1, 8, size=(4, 9, 9))
    masks = rng.integers(0, 256, size=(4, 9, 9)).astype(np.uint8)
    masks[:, :3] = 0  # unlabelled cells do not count
    labelled = actions[masks != 0].tolist()
    assert modal_action_share(actions, masks) == pytest.approx(Counter(labelled).most_common(1)[0][1] / len(labelled))
    assert modal_action_share(np.full((2, 5, 5), 4), np.ones((2, 5, 5), dtype=np.uint8)) == 1.0
    no_action = np.full((2, 5, 5), -1)  # a plan that reaches no cell is not a constant policy
    assert modal_action_share(no_action, np.ones((2, 5, 5), dtype=np.uint8)) == 0.0


def test_a_run_that_collapses_to_one_action_is_flagged(tiny, tmp_path):
    """Adam at lr 1 kills DCNN's ReLUs: every cell gets the same action, and the sidecar and the command say so."""
    directory, _, _ = tiny
    out = tmp_path / "collapsed"
    _, result = _compare_train(directory, out, "dcnn", "--epochs", "2", "--lr", "1.0", eval_maps=2)
    sidecar = json.loads((out / "weights.json").read_text())
    assert sidecar["training"]["collapsed"] and sidecar["metrics"]["modal_action_share"] == 1.0
    assert "constant policy" in result.stderr
    assert collapsed({"modal_action_share": 0.96}) and collapsed({"modal_action_share": 0.3}) is False
    assert collapsed({}) is None  # a row from before the field: not measured


def test_the_saved_weights_are_the_best_validation_epoch(tiny, tmp_path):
    directory, _, _ = tiny
    config = TrainConfig("dcnn", epochs=4, lr=2e-2, batch_size=8, threads=1, eval_maps=2, validation=0.3)
    sidecar = train(config, directory, tmp_path / "run", plot=False)
    history = json.loads((tmp_path / "run" / "metrics.json").read_text())
    chosen = sidecar["training"]["weights_epoch"]
    scores = [row["validation_accuracy"] for row in history]
    assert chosen == scores.index(max(scores)) + 1
    checkpoint_tensors, _ = read_checkpoint(tmp_path / "run")
    weights = load_file(tmp_path / "run" / "weights.safetensors")
    assert all(torch.equal(weights[name], checkpoint_tensors[f"best.{name}"]) for name in weights)
    if chosen < len(history):  # then the kept weights are not the last epoch's
        assert not all(torch.equal(weights[name], checkpoint_tensors[f"model.{name}"]) for name in weights)
    # a run's checkpoint, read before its end, gives the network those weights would
    network, config, document = checkpoint_network(tmp_path / "run")
    assert config.arch == "dcnn" and not network.training and document["epoch"] == len(history)
    assert all(torch.equal(tensor, weights[name]) for name, tensor in network.state_dict().items())


def test_precision_is_recorded_and_a_resume_in_another_precision_is_refused(tiny, tmp_path):
    directory, _, _ = tiny
    config = TrainConfig("dcnn", epochs=1, batch_size=32, threads=1, eval_maps=2, precision="bf16")
    sidecar = train(config, directory, tmp_path / "bf16", plot=False)
    assert sidecar["training"]["precision_used"] == "bf16" and sidecar["training"]["precision"] == "bf16"
    assert json.loads((tmp_path / "bf16" / "checkpoint.json").read_text())["precision"] == "bf16"
    assert np.isfinite(sidecar["metrics"]["loss"])
    with pytest.raises(TrainingError, match="trained in bf16.*--precision bf16"):
        train(replace(config, epochs=2, precision="fp32"), directory, tmp_path / "bf16", resume=True, plot=False)
    resumed = train(replace(config, epochs=2), directory, tmp_path / "bf16", resume=True, plot=False)
    assert resumed["training"]["epochs_done"] == 2


def test_auto_precision_is_bf16_exactly_where_the_hardware_has_it():
    cpu = torch.device("cpu")
    capabilities = torch.cpu.get_capabilities()
    native = bool(capabilities.get("amx_bf16") or capabilities.get("avx512_bf16"))
    assert resolve_precision("auto", cpu) == ("bf16" if native else "fp32")
    assert resolve_precision("fp32", cpu) == "fp32" and resolve_precision("bf16", cpu) == "bf16"
    with pytest.raises(PrecisionError, match="unknown precision"):
        resolve_precision("fp16", cpu)


def test_train_options_that_cannot_work_are_refused(tiny, tmp_path):
    directory, _, _ = tiny
    args = ["train", "--model", "dcnn", "--dataset", str(directory), "--no-progress", "--threads", "1"]
    for extra, message in ((["--patience", "2", "--validation", "0"], "patience needs a validation"),
                           (["--precision", "fp16"], "fp16"), (["--validation", "1"], "validation"),
                           (["--dataset", f"{directory}/."], "is given twice")):  # fmt: skip
        result = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "x"), *extra])
        assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output, result.output


def test_init_fine_tunes_from_weights_records_them_and_resumes(tiny, tmp_path):
    directory, train_set, test_set = tiny
    base = fit(TrainConfig("dbcnn-coord", epochs=1, threads=1, eval_maps=4), train_set, test_set, tmp_path / "base", plot=False)
    init = str(tmp_path / "base" / "weights.safetensors")
    config = TrainConfig("dbcnn-coord-ctx", epochs=2, batch_size=16, threads=1, eval_maps=4, init=init)
    whole = fit(config, train_set, test_set, tmp_path / "whole", plot=False)
    assert whole["training"]["init"]["sha256"] == base["sha256"] and whole["training"]["init"]["model"] == "dbcnn-coord"

    def stop(epoch, batch, batches):
        if epoch == 1:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        fit(config, train_set, test_set, tmp_path / "cut", plot=False, callback=stop)
    resumed = fit(config, train_set, test_set, tmp_path / "cut", resume=True, plot=False)
    assert resumed["training"]["init"] == whole["training"]["init"]
    a, b = load_file(tmp_path / "whole" / "weights.safetensors"), load_file(tmp_path / "cut" / "weights.safetensors")
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(TrainingError, match="another run"):  # the init is part of what a resume must keep
        fit(TrainConfig("dbcnn-coord-ctx", epochs=3, batch_size=16, threads=1, eval_maps=4), train_set, test_set,
            tmp_path / "cut", resume=True, plot=False)  # fmt: skip

    args = ["train", "--model", "dbcnn", "--dataset", str(directory), "--out", str(tmp_path / "bad"), "--init", init]
    wrong = CliRunner().invoke(cli, [*args, "--epochs", "1", "--no-progress"])
    assert wrong.exit_code == 2 and "reprocessing.0.0.weight" in wrong.output and "Traceback" not in wrong.output


def test_a_fine_tuning_run_scores_its_start_and_keeps_it_when_no_epoch_beats_it(tiny, tmp_path):
    directory, train_set, test_set = tiny
    base = train(TrainConfig("dcnn", epochs=4, batch_size=8, lr=3e-3, threads=1, eval_maps=4), directory, tmp_path / "base", plot=False)
    init = str(tmp_path / "base" / "weights.safetensors")
    # a learning rate this large wrecks the network in its first steps, so the start stays the best validation epoch
    wrecked = TrainConfig("dcnn", epochs=2, batch_size=8, lr=50.0, threads=1, eval_maps=4, init=init)
    sidecar = train(wrecked, directory, tmp_path / "wrecked", plot=True)
    history = json.loads((tmp_path / "wrecked" / "metrics.json").read_text())
    assert [row["epoch"] for row in history] == [0, 1, 2] and history[0]["loss"] is None
    assert history[0]["validation_accuracy"] == pytest.approx(base["metrics"]["validation_accuracy"])  # the same weights
    assert max(row["validation_accuracy"] for row in history[1:]) < history[0]["validation_accuracy"]
    assert sidecar["training"]["weights_epoch"] == 0 and sidecar["training"]["epochs_done"] == 2
    assert sidecar["metrics"] == history[0]
    kept, start = load_file(tmp_path / "wrecked" / "weights.safetensors"), load_file(init)
    assert all(torch.equal(kept[name], start[name]) for name in start)
    assert (tmp_path / "wrecked" / "metrics.png").stat().st_size > 0


def test_several_datasets_train_on_their_mixture(tiny, tmp_path):
    directory, train_set, test_set = tiny
    mazes = tmp_path / "maze16"
    build_dataset(DatasetConfig("grid-maze-v1", {"size": 16}, maps=14, goals_per_map=1, starts_per_goal=4), mazes, workers=1)
    config = TrainConfig("dcnn", epochs=1, batch_size=32, threads=1, eval_maps=4, validation=0.0)
    sidecar = train(config, [directory, mazes], tmp_path / "mix", plot=False)
    parts = sidecar["dataset"]["parts"]
    assert sidecar["dataset"]["id"] == "mixture" and [p["id"] for p in parts] == ["tiny-grid16", "grid-maze-v1"]
    assert sidecar["dataset"]["samples"] == len(train_set) + 12  # 12 of the 14 maze maps train
    assert sidecar["test_dataset"]["samples"] == len(test_set) + 2
    other = tmp_path / "maze20"
    build_dataset(DatasetConfig("grid-maze-v1", {"size": 20}, maps=7, goals_per_map=1, starts_per_goal=4), other, workers=1)
    with pytest.raises(TrainingError, match="one layout"):
        train(config, [directory, other], tmp_path / "bad", plot=False)
