"""The learned models, one table, without importing torch.

A *model id* names an architecture plus its input choices: ``dbcnn``,
``vin``, ``resnet`` and ``dcnn`` are the paper's networks; ``dbcnn-coord`` is
DB-CNN fed goal-relative coordinate channels as well (see
:mod:`learned.inputs`), the variant the paper's network needs to see a
distant goal; ``dbcnn-coord-ctx`` adds a coarse context branch to it, so
each cell sees the obstacles of the whole map; ``dbcnn-flat`` is DB-CNN with
branch one's features kept on a 4 x 4 layout for Fc-1, the size of the
paper's Fc-1 input on 64 x 64 maps, where ``dbcnn`` averages them over the map (it is trained
outside the reproduction, whose record it would change); ``vin-perception`` plans by
value iteration on the cost map its perception layers estimate (on Mars
images it starts from the perception model's weights, which the
reproduction does not train, so the reproduction leaves it out).

:data:`MODELS` is the only list of them: the planner classes
(:mod:`learned.planners`), the training command's choices, the
reproduction's tables and figures, and the model table of docs/models.md
all come from it.  A new model is one :class:`Model` row here, plus its line
in ``[project.entry-points."roverbench.planners"]`` of pyproject.toml
(entry points are static; a test checks the two agree).
``NetworkConfig`` is what a weights file records to rebuild the network exactly.

:data:`PERCEPTION` is the one learned model that is not a policy: it maps an
image to a cost grid for an exact planner (:mod:`learned.perception`), is
trained by the same trainer on the same datasets, and serves the planner
``astar-learned-map`` rather than giving a planner of its own name.
"""

from __future__ import annotations

import difflib
from dataclasses import asdict, dataclass

from .inputs import input_channels

ARCHITECTURES = ("dbcnn", "dbcnn-ctx", "dbcnn-flat", "vin", "resnet", "dcnn", "perception", "vin-perception")
#: The architectures that plan by K value iterations (K can be changed at inference).
VALUE_ITERATION_ARCHS = ("vin", "vin-perception")
#: The perception model's id (and architecture): image -> obstacle and cost estimate per cell.
PERCEPTION = "perception"
#: Where the planner classes made from :data:`MODELS` live (the module their entry points name).
PLANNER_MODULE = "learned.planners"


@dataclass(frozen=True)
class Model:
    """One learned model: its network, its inputs, and how planners, tables and figures name it."""

    id: str
    arch: str
    #: fed the goal-relative coordinate channels too
    coords: bool
    #: its name in the reproduction's tables and figures (the paper's, where the paper has the network)
    label: str
    #: the planner's one-line description (``planners.available()``, ``compare planners``)
    description: str
    #: the name of its planner class in :data:`PLANNER_MODULE`; stored results record it, so it never changes
    planner_class: str
    #: drawn in the reproduction's value-map figure (the Fig. 5.2 analogue)
    value_map: bool = True
    #: trained and tabled by ``compare reproduce paper`` (the paper's networks and the variants its record holds)
    in_reproduction: bool = True

    def __post_init__(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"model {self.id!r}: unknown architecture {self.arch!r}; known: {', '.join(ARCHITECTURES)}")

    @property
    def entry_point(self) -> str:
        """The target of its ``roverbench.planners`` entry point in pyproject.toml."""
        return f"{PLANNER_MODULE}:{self.planner_class}"


def _by_id(*models: Model) -> dict[str, Model]:
    table = {model.id: model for model in models}
    if len(table) != len(models):
        raise ValueError("two learned models share an id")
    return table


#: Every learned model by id, in the order of the reproduction's table columns.
MODELS: dict[str, Model] = _by_id(
    Model(id="dbcnn", arch="dbcnn", coords=False, label="DB-CNN", planner_class="DBCNNPlanner",
          description="DB-CNN (paper Table 3.1): one forward pass gives Q everywhere, greedy rollouts"),
    Model(id="dbcnn-coord", arch="dbcnn", coords=True, label="DB-CNN + coords", planner_class="DBCNNCoordPlanner",
          description="DB-CNN fed goal-relative coordinate channels too (so it sees where a distant goal is)"),
    Model(id="dbcnn-coord-ctx", arch="dbcnn-ctx", coords=True, label="DB-CNN + coords + context",
          planner_class="DBCNNCoordContextPlanner",
          description="dbcnn-coord plus a coarse context branch, so each cell sees the obstacles of the whole map"),
    Model(id="dbcnn-flat", arch="dbcnn-flat", coords=False, label="DB-CNN, flattened Fc-1",
          planner_class="DBCNNFlatPlanner", in_reproduction=False,
          description="DB-CNN whose Fc-1 reads branch one's features on a 4x4 layout (the paper's Fc-1 input size on 64x64 "
                      "maps), not their global average"),
    Model(id="vin", arch="vin", coords=False, label="VIN", planner_class="VINPlanner",
          description="Value Iteration Network (K recurrent value iterations), read out at every cell"),
    Model(id="resnet", arch="resnet", coords=False, label="ResNet", planner_class="ResNetPlanner",
          description="DB-CNN without branch one (local residual features only)"),
    Model(id="dcnn", arch="dcnn", coords=False, label="DCNN", planner_class="DCNNPlanner", value_map=False,
          description="ResNet with its residual layers replaced by plain convolutions"),
    Model(id="vin-perception", arch="vin-perception", coords=False, label="VIN on learned perception",
          planner_class="VINPerceptionPlanner", in_reproduction=False,
          description="value iterations of the move rule on the cost map its perception layers estimate from the image"),
)  # fmt: skip


def get_model(model: str) -> Model:
    """The row of ``model``; an unknown id fails with close matches."""
    if model not in MODELS:
        close = difflib.get_close_matches(model, list(MODELS), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"unknown model {model!r}{hint}; known: {', '.join(MODELS)}")
    return MODELS[model]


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
        """What the network reads: the image, plus the goal (and coordinate) channels for a policy."""
        if self.arch == PERCEPTION:
            return self.image_channels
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


def trainable() -> tuple[str, ...]:
    """Every model ``compare train`` trains: the policies of :data:`MODELS` and :data:`PERCEPTION`."""
    return (*MODELS, PERCEPTION)


def model_config(model: str, image_channels: int, cell_px: int, vin_iterations: int = 80) -> NetworkConfig:
    """The network configuration of a model id for images of ``image_channels`` channels and ``cell_px``."""
    if model == PERCEPTION:
        return NetworkConfig(PERCEPTION, image_channels=image_channels, cell_px=cell_px)
    row = get_model(model)
    return NetworkConfig(row.arch, image_channels=image_channels, cell_px=cell_px, coords=row.coords, vin_iterations=vin_iterations)
