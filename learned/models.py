"""Model ids and network configurations, without importing torch.

A *model id* names an architecture plus its input choices: ``dbcnn``,
``vin``, ``resnet`` and ``dcnn`` are the paper's networks; ``dbcnn-coord`` is
DB-CNN fed goal-relative coordinate channels as well (see
:mod:`learned.inputs`), the variant the paper's network needs to see a
distant goal.  ``NetworkConfig`` is what a weights file records to rebuild
the network exactly.
"""

from __future__ import annotations

import difflib
from dataclasses import asdict, dataclass

from .inputs import input_channels

ARCHITECTURES = ("dbcnn", "dbcnn-ctx", "vin", "resnet", "dcnn")

#: model id -> (architecture, coordinate channels)
MODELS: dict[str, tuple[str, bool]] = {
    "dbcnn": ("dbcnn", False),
    "dbcnn-coord": ("dbcnn", True),
    "dbcnn-coord-ctx": ("dbcnn-ctx", True),
    "vin": ("vin", False),
    "resnet": ("resnet", False),
    "dcnn": ("dcnn", False),
}


@dataclass(frozen=True)
class NetworkConfig:
    """Everything needed to rebuild a network; stored in the weights sidecar."""

    arch: str
    image_channels: int = 1
    cell_px: int = 1
    coords: bool = False
    vin_iterations: int = 80
    vin_hidden: int = 150
    vin_q_channels: int = 10

    def __post_init__(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"unknown architecture {self.arch!r}; known: {', '.join(ARCHITECTURES)}")
        for name in ("image_channels", "cell_px", "vin_iterations", "vin_hidden", "vin_q_channels"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer; got {value!r}")
        if not isinstance(self.coords, bool):
            raise ValueError(f"coords must be a bool; got {self.coords!r}")

    @property
    def in_channels(self) -> int:
        return input_channels(self.image_channels, self.coords)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> NetworkConfig:
        if not isinstance(data, dict):
            raise ValueError(f"a network config must be a JSON object; got {type(data).__name__}")
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"network config has unknown fields {unknown}")
        return cls(**data)


def model_config(model: str, image_channels: int, cell_px: int, vin_iterations: int = 80) -> NetworkConfig:
    """The network configuration of a model id for images of ``image_channels`` channels and ``cell_px``."""
    if model not in MODELS:
        close = difflib.get_close_matches(model, list(MODELS), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"unknown model {model!r}{hint}; known: {', '.join(MODELS)}")
    arch, coords = MODELS[model]
    return NetworkConfig(arch, image_channels=image_channels, cell_px=cell_px, coords=coords, vin_iterations=vin_iterations)
