"""Weights files: round trip, and clear failures on corruption, a wrong model, wrong shapes or a wrong map."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import terrain
from learned import weights as weights_module
from learned.inputs import batch_inputs
from learned.models import MODELS, NetworkConfig
from learned.networks import build_network, memory_format, network_from_weights
from learned.weights import WeightsError, load_network, read_sidecar, resolve, save_weights, shipped


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(4)
    network = build_network(NetworkConfig("dbcnn", coords=True))
    files = save_weights(
        tmp_path / "net", network.state_dict(), "dbcnn-coord", NetworkConfig("dbcnn", coords=True), {"metrics": {"x": 1}}
    )
    return network, files


def test_round_trip_gives_the_same_network(saved):
    network, files = saved
    loaded = network_from_weights(read_sidecar(files.tensors_path))
    for (name, a), (other, b) in zip(network.state_dict().items(), loaded.state_dict().items()):
        assert name == other and torch.equal(a, b)
    x = torch.from_numpy(batch_inputs(np.zeros((1, 1, 10, 13)), np.array([[4, 4]]), 1, True))
    with torch.inference_mode():
        assert torch.equal(network.eval()(x), loaded(x))
    assert read_sidecar(files.sidecar_path).sidecar["metrics"] == {"x": 1}
    assert files.tensors_path.read_bytes()[8:9] == b"{"  # a safetensors header, not a pickle


def test_the_same_weights_save_to_the_same_bytes(saved, tmp_path):
    """Two runs that train identical weights must be recognisable by their files' sha256."""
    network, files = saved
    config = NetworkConfig("dbcnn", coords=True)
    again = [save_weights(tmp_path / f"again{i}", network.state_dict(), "dbcnn-coord", config) for i in range(6)]
    assert {w.sidecar["sha256"] for w in again} == {files.sidecar["sha256"]}


def test_negligible_weights_are_stored_as_zero(tmp_path):
    """Weights below 1e-20 would make CPU arithmetic subnormal (many times slower); they are saved as 0."""
    config = NetworkConfig("resnet")
    state = build_network(config).state_dict()
    name = next(iter(state))
    state[name].view(-1)[:3] = torch.tensor([1e-30, -3e-21, 0.25])
    files = save_weights(tmp_path / "tiny", state, "resnet", config)
    loaded = network_from_weights(read_sidecar(files.sidecar_path)).state_dict()[name].view(-1)
    assert loaded[:3].tolist() == [0.0, 0.0, 0.25]


def test_a_flipped_byte_is_caught(saved):
    _, files = saved
    data = bytearray(files.tensors_path.read_bytes())
    data[-5] ^= 0xFF
    files.tensors_path.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match="sha256 does not match"):
        network_from_weights(read_sidecar(files.tensors_path))


def test_truncated_tensors_with_a_matching_hash_are_caught(saved):
    _, files = saved
    data = files.tensors_path.read_bytes()[:-100]
    files.tensors_path.write_bytes(data)
    sidecar = json.loads(files.sidecar_path.read_text())
    sidecar["sha256"] = weights_module._sha256(data)
    files.sidecar_path.write_text(json.dumps(sidecar))
    with pytest.raises(WeightsError, match="not a readable safetensors file"):
        network_from_weights(read_sidecar(files.tensors_path))


def test_a_sidecar_describing_another_network_is_caught(saved):
    _, files = saved
    sidecar = json.loads(files.sidecar_path.read_text())
    sidecar["network"]["coords"] = False  # claims 2 input channels; the tensors have 5
    files.sidecar_path.write_text(json.dumps(sidecar))
    with pytest.raises(WeightsError, match="do not fit"):
        network_from_weights(read_sidecar(files.tensors_path))


def test_missing_or_foreign_files_fail_clearly(saved, tmp_path):
    _, files = saved
    with pytest.raises(WeightsError, match="needs its .json"):
        read_sidecar(tmp_path / "nothing.safetensors")
    (tmp_path / "other.json").write_text(json.dumps({"format": "something-else"}))
    (tmp_path / "other.safetensors").write_bytes(b"")
    with pytest.raises(WeightsError, match="not a roverbench weights sidecar"):
        read_sidecar(tmp_path / "other.json")
    (tmp_path / "other.json").write_text("{not json")
    with pytest.raises(WeightsError, match="not valid JSON"):
        read_sidecar(tmp_path / "other.json")


def test_resolve_checks_model_and_map(saved):
    _, files = saved
    assert resolve(str(files.tensors_path), "dbcnn-coord", 1, 1).model == "dbcnn-coord"
    with pytest.raises(WeightsError, match="but the planner is 'vin'"):
        resolve(str(files.tensors_path), "vin", 1, 1)
    with pytest.raises(WeightsError, match="this map has 2 channel"):
        resolve(str(files.tensors_path), "dbcnn-coord", 2, 4)
    with pytest.raises(WeightsError, match="neither a shipped name"):
        resolve("no-such-weights", "dbcnn", 1, 1)


def test_auto_without_fitting_weights_says_how_to_train():
    with pytest.raises(WeightsError, match="compare train --model dcnn"):
        resolve("auto", "dcnn", image_channels=7, cell_px=3)


def test_shipped_weights_cover_every_model_on_grid_and_mars_maps_and_load():
    found = shipped()
    grid = terrain.make("grid-rects-v1", size=16, seed=0)
    mars = terrain.make("mars-synth-v1", size=64, seed=0)
    for world in (grid, mars):
        for model in MODELS:
            weights = resolve("auto", model, world.image.shape[0], world.cell_px)
            assert weights.name in found
            network_from_weights(weights)  # hash and shapes check out
            assert (weights.config.arch, weights.config.coords) == (MODELS[model].arch, MODELS[model].coords)
            assert weights.sidecar["training"]["command"].startswith(("compare train", "compare reproduce paper"))
            assert weights.sidecar["dataset"]["sha256"]


def test_load_network_runs_each_network_in_its_memory_format_in_eval_mode():
    """VIN stays in the default layout, the others go channels-last: the planners and the reproduction load alike."""
    for model in ("dbcnn", "vin"):
        network, config, device = load_network("grid64", model, 1, 1, "cpu")
        kernels = [p for p in network.parameters() if p.dim() == 4]
        assert not network.training and device == torch.device("cpu") and config == resolve("grid64", model, 1, 1).config
        assert all(p.is_contiguous(memory_format=memory_format(config)) for p in kernels)
        assert any(not p.is_contiguous() for p in kernels) == (model != "vin")


def test_auto_picks_the_paper_suites_weights_and_others_go_by_name(tmp_path, monkeypatch):
    """A second shipped set for the same maps (a mixture's) never changes what ``weights="auto"`` loads."""
    import shutil

    from learned import weights as weights_module

    shipped_copy = tmp_path / "weights"
    shutil.copytree(weights_module.SHIPPED_DIR, shipped_copy)
    for suffix in (".safetensors", ".json"):
        shutil.copy(shipped_copy / f"dbcnn-coord-ctx-grid64{suffix}", shipped_copy / f"dbcnn-coord-ctx-aaa64{suffix}")
    monkeypatch.setattr(weights_module, "SHIPPED_DIR", shipped_copy)
    assert weights_module.resolve("auto", "dbcnn-coord-ctx", 1, 1).name == "dbcnn-coord-ctx-grid64"
    assert weights_module.resolve("aaa64", "dbcnn-coord-ctx", 1, 1).name == "dbcnn-coord-ctx-aaa64"


@pytest.mark.parametrize("model", ["dbcnn-coord-ctx", "vin"])
def test_the_shipped_mixture_weights_go_by_name_only(model):
    from learned import weights as weights_module

    mixture = weights_module.resolve("mix64", model, 1, 1)
    assert mixture.name == f"{model}-mix64" and len(mixture.sidecar["dataset"]["parts"]) == 4
    assert weights_module.resolve("auto", model, 1, 1).name == f"{model}-grid64"
    network = network_from_weights(mixture)  # hash and shapes check out
    if model == "vin":  # rebuilt with the K it was trained with, twice the grid VIN's, for the mazes' long paths
        assert network.iterations == mixture.config.vin_iterations == 160
