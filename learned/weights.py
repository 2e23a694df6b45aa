"""Network weights on disk: ``<stem>.safetensors`` plus a ``<stem>.json`` sidecar; never pickle.

The sidecar says what the tensors are (model id, network configuration,
input channels, tensor names and shapes), where they came from (dataset id
and hash, training command, seed, duration) and how good they are (metrics),
and carries the sha256 of the tensor file.  Loading checks, in order: the
sidecar parses and is ours; the model is the one asked for; the tensor file
hashes to the recorded sha256 (corruption or a swapped file); its tensors
match, name for name and shape for shape, a network rebuilt from the
recorded configuration; the input matches the map.  Each failure is a
:class:`WeightsError` that names the file and the problem.

Shipped weights live in ``learned/weights/`` inside the package and are
named ``<model>-<suite>`` (``dbcnn-grid64``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from . import atomic
from .inputs import INPUT_VERSION
from .models import NetworkConfig, trainable

FORMAT = "roverbench-weights"
FORMAT_VERSION = 1
SHIPPED_DIR = Path(__file__).with_name("weights")
#: The suites whose shipped weights ``weights="auto"`` picks from (the paper's two datasets); others, such as the
#: mixture-trained ``*-mix64``, are chosen by name.
AUTO_SUITES = ("grid64", "mars128")


class WeightsError(ValueError):
    """Weights that cannot be used as asked: missing, corrupted, or made for another model or input."""


@dataclass(frozen=True)
class WeightsFile:
    """A resolved pair of files and its parsed sidecar."""

    tensors_path: Path
    sidecar_path: Path
    sidecar: dict

    @property
    def model(self) -> str:
        return self.sidecar["model"]

    @property
    def config(self) -> NetworkConfig:
        return NetworkConfig.from_json(self.sidecar["network"])

    @property
    def name(self) -> str:
        return self.tensors_path.stem


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


#: Weights smaller than this in magnitude are stored as 0 (see :func:`flush_negligible`).
NEGLIGIBLE = 1e-20


def flush_negligible(tensor: Any) -> Any:
    """``tensor`` with every float of magnitude below :data:`NEGLIGIBLE` set to 0.

    An L2 term drives the weights of dead channels towards zero without end;
    once they are tiny, their products with small activations are subnormal
    floats, and CPU arithmetic on subnormals is many times slower (one
    shipped network ran its forward pass 4-15x slower until they were
    zeroed).  A weight below 1e-20 moves no output by a meaningful amount.
    """
    import torch

    if not tensor.is_floating_point():
        return tensor
    return torch.where(tensor.abs() < NEGLIGIBLE, torch.zeros_like(tensor), tensor)


def save_weights(
    stem: str | Path, state: dict[str, Any], model: str, config: NetworkConfig, info: dict | None = None
) -> WeightsFile:
    """Write ``state`` (name -> torch tensor) as ``stem.safetensors`` with its ``stem.json`` sidecar (negligible weights zeroed)."""
    from safetensors.torch import save

    if model not in trainable():
        raise WeightsError(f"unknown model {model!r}; known: {', '.join(trainable())}")
    stem = Path(stem)
    if stem.suffix in (".safetensors", ".json"):
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    tensors = {name: flush_negligible(tensor.detach().to("cpu").contiguous()) for name, tensor in state.items()}
    # One metadata entry: safetensors writes a metadata map in arbitrary order, and two
    # entries made identical weights hash differently from one save to the next.
    data = save(tensors, metadata={FORMAT: model})
    sidecar = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "model": model,
        "network": config.to_json(),
        "input": {
            "version": INPUT_VERSION,
            "image_channels": config.image_channels,
            "cell_px": config.cell_px,
            "coords": config.coords,
            "channels": config.in_channels,
        },
        "tensors": {name: list(tensor.shape) for name, tensor in tensors.items()},
        "parameters": int(sum(tensor.numel() for tensor in tensors.values())),
        "sha256": _sha256(data),
        **(info or {}),
    }
    tensors_path, sidecar_path = stem.with_suffix(".safetensors"), stem.with_suffix(".json")
    # Each file is replaced whole. A kill between the two renames leaves new
    # tensors beside the old sidecar, which loading refuses by their hash;
    # a training run re-saves its weights from the checkpoint when resumed.
    atomic.write_bytes(tensors_path, data)
    atomic.write_json(sidecar_path, sidecar)
    return WeightsFile(tensors_path, sidecar_path, sidecar)


def read_sidecar(path: str | Path) -> WeightsFile:
    """Parse and check the sidecar of a weights pair given by either file or their common stem."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".safetensors", ".json") else path
    tensors_path, sidecar_path = stem.with_suffix(".safetensors"), stem.with_suffix(".json")
    if not sidecar_path.is_file():
        raise WeightsError(f"{sidecar_path}: no weights sidecar (each .safetensors file needs its .json beside it)")
    if not tensors_path.is_file():
        raise WeightsError(f"{tensors_path}: the tensor file named by {sidecar_path.name} is missing")
    try:
        sidecar = json.loads(sidecar_path.read_text())
    except (ValueError, UnicodeDecodeError) as error:
        raise WeightsError(f"{sidecar_path}: not valid JSON ({error})") from None
    if not isinstance(sidecar, dict) or sidecar.get("format") != FORMAT:
        raise WeightsError(f"{sidecar_path}: not a roverbench weights sidecar")
    if sidecar.get("format_version") != FORMAT_VERSION:
        raise WeightsError(
            f"{sidecar_path}: weights format version {sidecar.get('format_version')!r}; this roverbench reads {FORMAT_VERSION}"
        )
    for key in ("model", "network", "input", "tensors", "sha256"):
        if key not in sidecar:
            raise WeightsError(f"{sidecar_path}: sidecar lacks {key!r}")
    try:
        NetworkConfig.from_json(sidecar["network"])
    except (TypeError, ValueError) as error:
        raise WeightsError(f"{sidecar_path}: bad network configuration ({error})") from None
    if sidecar["input"].get("version") != INPUT_VERSION:
        raise WeightsError(
            f"{sidecar_path}: made for network input version {sidecar['input'].get('version')!r}; this roverbench builds version {INPUT_VERSION}"
        )
    return WeightsFile(tensors_path, sidecar_path, sidecar)


def load_state(weights: WeightsFile, expected: dict[str, tuple[int, ...]]) -> dict[str, Any]:
    """The tensors of ``weights``, after checking their hash and that names and shapes equal ``expected``."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    data = _checked_bytes(weights)
    try:
        state = load(data)
    except (SafetensorError, ValueError, RuntimeError) as error:
        raise WeightsError(f"{weights.tensors_path}: not a readable safetensors file ({error})") from None
    found = {name: tuple(tensor.shape) for name, tensor in state.items()}
    if found != expected:
        missing = sorted(set(expected) - set(found))
        extra = sorted(set(found) - set(expected))
        wrong = sorted(name for name in set(found) & set(expected) if found[name] != expected[name])
        parts = [f"missing {missing}" if missing else "", f"unexpected {extra}" if extra else ""]
        parts += [f"{name} is {list(found[name])}, network needs {list(expected[name])}" for name in wrong[:3]]
        raise WeightsError(
            f"{weights.tensors_path}: tensors do not fit a {weights.model} network: " + "; ".join(p for p in parts if p)
        )
    return state


def _checked_bytes(weights: WeightsFile) -> bytes:
    """The tensor file's bytes, after checking that they hash to the sidecar's sha256."""
    data = weights.tensors_path.read_bytes()
    if _sha256(data) != weights.sidecar["sha256"]:
        raise WeightsError(
            f"{weights.tensors_path}: sha256 does not match its sidecar {weights.sidecar_path.name} (corrupted or replaced file)"
        )
    return data


def verify(source: str | Path, model: str) -> WeightsFile:
    """The weights ``source`` names, checked to be ``model``'s and intact (what a planner checks when it is built)."""
    weights = _of_model(find(source, model), model)
    _checked_bytes(weights)
    return weights


def _of_model(weights: WeightsFile, model: str) -> WeightsFile:
    if weights.model != model:
        raise WeightsError(f"{weights.tensors_path}: weights of model {weights.model!r}, but the planner is {model!r}")
    return weights


def shipped() -> dict[str, WeightsFile]:
    """The weights shipped inside the package, by name (``<model>-<suite>``)."""
    found = {}
    for path in sorted(SHIPPED_DIR.glob("*.json")):
        weights = read_sidecar(path)
        found[weights.name] = weights
    return found


def find(source: str | Path, model: str | None = None) -> WeightsFile:
    """The weights named by ``source``: a shipped name (``"dbcnn-grid64"``), a shipped suite of
    ``model`` (``"grid64"``), or a path to a ``.safetensors`` / ``.json`` file or their stem."""
    text = str(source)
    names = shipped()
    if text in names:
        return names[text]
    if model is not None and f"{model}-{text}" in names:
        return names[f"{model}-{text}"]
    if Path(text).with_suffix(".json").is_file() or Path(text).is_file():
        return read_sidecar(text)
    raise WeightsError(f"weights {text!r} are neither a shipped name ({', '.join(names) or 'none shipped'}) nor an existing file")


def load_into(network: Any, weights: WeightsFile) -> int:
    """Copy every tensor of ``weights`` into ``network`` (fine-tuning); returns how many were copied.

    The network must hold each of those tensors, by name and shape; its other
    tensors keep their values.  This is how ``dbcnn-coord`` weights start a
    ``dbcnn-coord-ctx`` run: every layer but the new context branch.
    """
    own = {name: tuple(tensor.shape) for name, tensor in network.state_dict().items()}
    foreign = sorted(set(weights.sidecar["tensors"]) - set(own))
    if foreign:
        raise WeightsError(
            f"{weights.tensors_path}: {weights.model} tensors {foreign[:3]} have no counterpart in this network"
        )
    state = load_state(weights, {name: own[name] for name in weights.sidecar["tensors"]})
    network.load_state_dict(state, strict=False)
    return len(state)


def resolve(source: str | Path, model: str, image_channels: int, cell_px: int) -> WeightsFile:
    """Find the weights ``source`` names for ``model`` on maps with these image channels and ``cell_px``.

    ``source`` is ``"auto"`` (the shipped weights of this model, for one of
    :data:`AUTO_SUITES`, that fit the map), a shipped suite (``"grid64"``) or name (``"dbcnn-grid64"``), or a
    path to a ``.safetensors`` / ``.json`` file or their stem.
    """
    if str(source) == "auto":
        fitting = [
            w
            for w in shipped().values()
            if w.model == model
            and w.name.removeprefix(f"{model}-") in AUTO_SUITES
            and (w.config.image_channels, w.config.cell_px) == (image_channels, cell_px)
        ]
        if not fitting:
            raise WeightsError(
                f"no shipped {model} weights fit maps with {image_channels} image channel(s) and cell_px={cell_px}; "
                f"shipped: {', '.join(shipped()) or 'none'}. Train some with "
                f"`compare train --model {model} --dataset DIR --out RUN` and pass weights='RUN/weights.safetensors'"
            )
        weights = fitting[0]
    else:
        weights = _of_model(find(source, model), model)
    config = weights.config
    if (config.image_channels, config.cell_px) != (image_channels, cell_px):
        raise WeightsError(
            f"{weights.tensors_path}: made for {config.image_channels} image channel(s) at cell_px={config.cell_px}; "
            f"this map has {image_channels} channel(s) at cell_px={cell_px}"
        )
    return weights


class LoadedNetwork(NamedTuple):
    """A network ready for inference: the module, the configuration it was built from, the torch device it is on."""

    network: Any
    config: NetworkConfig
    device: Any


def load_network(source: str | Path, model: str, image_channels: int, cell_px: int, device: str = "auto") -> LoadedNetwork:
    """The ``model`` network ``source`` names (see :func:`resolve`) for such maps, checked, in eval mode on ``device``.

    The one way a trained network is loaded for inference (the planners, the
    reproduction's scoring and figures), so every caller runs it in the memory
    format it is fastest in (:func:`learned.networks.memory_format`).
    """
    from .networks import memory_format, network_from_weights, resolve_device

    weights = resolve(source, model, image_channels, cell_px)
    torch_device = resolve_device(device)
    network = network_from_weights(weights).to(torch_device, memory_format=memory_format(weights.config))
    return LoadedNetwork(network, weights.config, torch_device)
