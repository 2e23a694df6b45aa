"""Training checkpoints without pickle: tensors in ``checkpoint-<hash>.safetensors``, the rest in ``checkpoint.json``.

The tensor file holds the model (``model.*``), the optimizer's per-parameter
state (``optimizer.<index>.<key>``), torch's RNG state (``rng.*``) and any
extra tensors the trainer keeps (``best.*``: the best epoch's weights); the
JSON holds the epoch reached, the run configuration, the metrics history,
the optimizer's hyperparameters, numpy's RNG state and the sha256 of the
tensor file, which also names it.

Why the hash in the name: the two files must agree, and no rename replaces
two files at once. Each save writes a tensor file under a new name, then
replaces the JSON whose hash names it, then deletes the older tensor files,
so wherever an interruption falls, ``checkpoint.json`` names a complete
tensor file, the previous one or the new one.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load, save

from . import atomic
from .models import NetworkConfig
from .networks import build_network, memory_format

FORMAT = "roverbench-checkpoint"
#: Version 2 names its tensor file by its hash; version 1 (read, never written) kept it as ``checkpoint.safetensors``.
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
STATE = "checkpoint.json"
LEGACY_TENSORS = "checkpoint.safetensors"
#: Tensor files a save may delete: its own earlier ones, version 1's, and the scratch files of a killed save.
OWN_TENSOR_FILES = re.compile(r"(checkpoint(-[0-9a-f]{16})?|\.checkpoint-[0-9a-f]{16}\.tmp)\.safetensors")


class CheckpointError(ValueError):
    """A checkpoint that is missing, damaged or from another run."""


def tensors_name(sha256: str) -> str:
    """The tensor file's name for contents of this sha256."""
    return f"checkpoint-{sha256[:16]}.safetensors"


def save_checkpoint(
    directory: Path,
    network: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    state: dict[str, Any],
    extra: dict[str, torch.Tensor] | None = None,
) -> None:
    """Write the model, optimizer and RNG state plus the JSON ``state`` (epoch, run, history, numpy RNG).

    ``extra`` tensors (such as the best epoch's weights) are stored under their
    own names, which must not start with ``model.``, ``optimizer.`` or ``rng.``.
    """
    extra = extra or {}
    reserved = sorted(name for name in extra if name.split(".", 1)[0] in ("model", "optimizer", "rng"))
    if reserved:
        raise ValueError(f"extra checkpoint tensors may not use the reserved names {reserved}")
    tensors = {f"model.{name}": tensor.detach().cpu().contiguous() for name, tensor in network.state_dict().items()}
    tensors.update({name: tensor.detach().cpu().contiguous() for name, tensor in extra.items()})
    optimizer_state = optimizer.state_dict()
    for index, per_param in optimizer_state["state"].items():
        for key, value in per_param.items():
            tensors[f"optimizer.{index}.{key}"] = torch.as_tensor(value).detach().cpu().contiguous()
    tensors["rng.torch"] = torch.get_rng_state()
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        tensors["rng.cuda"] = torch.cuda.get_rng_state()
    data = save(tensors, metadata={"format": FORMAT})
    groups = [{k: v for k, v in group.items() if k != "params"} for group in optimizer_state["param_groups"]]
    document = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        **state,
        "optimizer": {"param_groups": groups, "params": [len(g["params"]) for g in optimizer_state["param_groups"]]},
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    kept = tensors_name(document["sha256"])
    directory.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(directory / kept, data)
    atomic.write_json(directory / STATE, document)
    for stale in directory.iterdir():
        if stale.name != kept and OWN_TENSOR_FILES.fullmatch(stale.name):
            stale.unlink()


def read_checkpoint(directory: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """(tensors, JSON state) of the checkpoint in ``directory``, after checking format and hash."""
    state_path = directory / STATE
    if not state_path.is_file():
        raise CheckpointError(f"{directory}: no checkpoint to resume ({STATE} is missing)")
    try:
        document = json.loads(state_path.read_text())
    except ValueError as error:
        raise CheckpointError(f"{state_path}: not valid JSON ({error})") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT or document.get("format_version") not in READABLE_VERSIONS:
        versions = " or ".join(map(str, READABLE_VERSIONS))
        raise CheckpointError(f"{state_path}: not a roverbench checkpoint of format version {versions}")
    sha256 = str(document.get("sha256"))
    tensors_path = directory / (tensors_name(sha256) if document["format_version"] > 1 else LEGACY_TENSORS)
    if not tensors_path.is_file():
        raise CheckpointError(f"{tensors_path}: missing (the tensor file {STATE} names)")
    data = tensors_path.read_bytes()
    if hashlib.sha256(data).hexdigest() != sha256:
        raise CheckpointError(f"{tensors_path}: sha256 does not match {STATE} (damaged, or from another save)")
    return load(data), document


def tensors_under(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The checkpoint tensors named ``<prefix>.<name>``, by ``name``: a state dict (``model``, ``best``); empty if none."""
    start = f"{prefix}."
    return {name[len(start) :]: tensor for name, tensor in tensors.items() if name.startswith(start)}


def checkpoint_network(directory: Path) -> tuple[torch.nn.Module, NetworkConfig, dict[str, Any]]:
    """The network of the training run in ``directory``, in eval mode on the CPU, with its config and JSON state.

    Its best validation epoch's weights where the run keeps them, else the last
    epoch's: what ``compare train`` would save if it stopped now, so a run still
    going can be scored without waiting for its end.
    """
    tensors, document = read_checkpoint(directory)
    config = NetworkConfig(**document["network"])
    network = build_network(config)
    network.load_state_dict(tensors_under(tensors, "best") or tensors_under(tensors, "model"), strict=True)
    return network.eval().to(memory_format=memory_format(config)), config, document


def restore(network: torch.nn.Module, optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], document: dict) -> None:
    """Load model, optimizer and torch RNG state from a checkpoint read with :func:`read_checkpoint`."""
    network.load_state_dict(tensors_under(tensors, "model"), strict=True)
    per_param: dict[int, dict[str, torch.Tensor]] = {}
    for name, tensor in tensors.items():
        if name.startswith("optimizer."):
            _, index, key = name.split(".", 2)
            per_param.setdefault(int(index), {})[key] = tensor
    groups, start = [], 0
    for group, count in zip(document["optimizer"]["param_groups"], document["optimizer"]["params"]):
        groups.append({**group, "params": list(range(start, start + count))})
        start += count
    optimizer.load_state_dict({"state": per_param, "param_groups": groups})
    torch.set_rng_state(tensors["rng.torch"])
    if "rng.cuda" in tensors and torch.cuda.is_available():
        torch.cuda.set_rng_state(tensors["rng.cuda"])
