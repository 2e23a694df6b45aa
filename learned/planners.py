"""The learned planners: one forward pass per (map, goal), then greedy rollouts for every rover at once.

There is one planner class per row of :data:`learned.models.MODELS`, made
here from that row; they join the registry through the
``roverbench.planners`` entry points, like any plugin.  Importing this module does not import torch (listing
planners stays fast); the network is built and its weights loaded, checked,
on the first ``plan`` and kept for later calls.

* setup (timed as the plan's setup): the map's image + a goal channel through
  the network, Q for all 8 actions at every cell, argmax per cell;
* solve_all: compiled greedy rollouts of all K rovers (learned.rollout),
  SOLVED / COLLISION / LOOP / STEP_LIMIT.

``weights="auto"`` picks the shipped weights of the model that fit the map
(image channels and ``cell_px``); a shipped name or a file path also works.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from planners.base import Planner
from planners.plan import Budget, Plan, RoverBatch
from terrain import Cell, Terrain

from .inputs import terrain_input
from .models import MODELS, Model
from .rollout import failure_messages, greedy_actions, rollout
from .weights import LoadedNetwork, load_network, verify


def check_device(device: object) -> None:
    """Refuse a device string torch would not take, without importing torch unless CUDA is asked for."""
    text = str(device)
    kind, _, index = text.partition(":")
    if kind not in ("auto", "cpu", "cuda", "mps") or (index and not (kind == "cuda" and index.isdigit())) or text.endswith(":"):
        raise ValueError(f"device {device!r}: expected auto, cpu, cuda, cuda:N or mps")
    if kind == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise ValueError(f"device {text!r}: torch sees no CUDA device on this machine")


@dataclass(frozen=True, eq=False)
class _Forward:
    """What setup leaves for the rollouts: the map, the goal, Q and the greedy action of every cell."""

    terrain: Terrain
    goal: Cell
    q: np.ndarray  # (8, h, w) float32
    actions: np.ndarray  # (h, w) int64


class LearnedPlanner(Planner):
    """Base of the learned planners; one subclass per model of the table (below) names its ``model``."""

    model: ClassVar[str] = ""
    #: One forward pass and rollouts bounded by ``max_steps``, whatever the Budget says; a rollout makes its path move by move.
    tags = frozenset({"learned", "batched", "needs_weights", "ignores_budget", "path_prefix"})

    def __init__(self, *, weights: str = "auto", device: str = "auto", max_steps: int | None = None) -> None:
        # Checked here, so that a bad value stops a run before any work rather than failing every task.
        if str(weights) != "auto":
            verify(weights, self.model)
        check_device(device)
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 0):
            raise ValueError(f"max_steps must be a non-negative integer or None; got {max_steps!r}")
        self.weights = weights
        self._device = device
        self.max_steps = max_steps
        self._networks: dict[tuple[int, int], LoadedNetwork] = {}

    # A planner must pickle (worker processes): drop the loaded networks, they reload on demand.
    def __getstate__(self) -> dict:
        return {**self.__dict__, "_networks": {}}

    @property
    def device(self) -> str:
        """The ``device`` hyperparameter as given (``auto``, ``cpu``, ``cuda``...)."""
        return self._device

    def plan(
        self,
        terrain: Terrain,
        goal: Cell,
        starts: Any,
        budget: Budget | float | None = None,
        seed: int | None = None,
        *,
        prefix_moves: int = 0,
    ) -> Plan:
        """As :meth:`Planner.plan`; the Plan records the torch device the forward pass ran on."""
        result = super().plan(terrain, goal, starts, budget=budget, seed=seed, prefix_moves=prefix_moves)
        used = self._networks.get((int(terrain.image.shape[0]), int(terrain.cell_px)))
        return replace(result, device=str(used.device)) if used else result

    def _network(self, terrain: Terrain) -> LoadedNetwork:
        """(network, config, torch device) for this map's image channels and cell_px, loaded once per planner."""
        key = (int(terrain.image.shape[0]), int(terrain.cell_px))
        if key not in self._networks:
            self._networks[key] = load_network(self.weights, self.model, *key, device=self.device)
        return self._networks[key]

    def q_values(self, terrain: Terrain, goal: Cell) -> np.ndarray:
        """Q (8, h, w) for every action at every cell of ``terrain`` with this goal, from one forward pass."""
        import torch

        from .evaluation import to_device

        network, config, device = self._network(terrain)
        x = to_device(terrain_input(terrain.image, terrain.cell_px, goal, config.coords), device, config)
        with torch.inference_mode():
            return network(x)[0].float().cpu().numpy()

    def value_map(self, terrain: Terrain, goal: Cell) -> np.ndarray:
        """The estimated value of every cell, max over actions of Q (the paper's Fig. 5.2)."""
        return self.q_values(terrain, goal).max(axis=0)

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Forward:
        q = self.q_values(terrain, goal)
        return _Forward(terrain, goal, q, greedy_actions(q))

    def solve_batch(self, state: _Forward, starts: np.ndarray, budget: Budget, seeds: np.ndarray | None) -> RoverBatch:
        cost = state.terrain.cost
        result = rollout(cost, state.actions, state.goal, starts, self.max_steps)
        offsets = np.zeros(len(starts) + 1, dtype=np.int64)
        offsets[1:] = result.offsets + result.lengths
        messages = failure_messages(cost, result)
        return RoverBatch.build(starts, result.codes, result.costs, offsets, result.cells, messages=messages)

    def solve_prefix(self, state: _Forward, starts: np.ndarray, moves: int, seeds: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """Each rover's first ``moves`` moves: the same greedy rollout, stopped after them."""
        limit = moves if self.max_steps is None else min(moves, self.max_steps)
        result = rollout(state.terrain.cost, state.actions, state.goal, starts, limit)
        offsets = np.zeros(len(starts) + 1, dtype=np.int64)
        offsets[1:] = result.offsets + result.lengths
        return offsets, result.cells


def _planner_class(model: Model) -> type[LearnedPlanner]:
    """The planner class of one row of the model table, named so that pickle finds it in this module."""
    namespace = {
        "__module__": __name__,
        "__qualname__": model.planner_class,
        "__doc__": f"The ``{model.id}`` planner: {model.description}.",
        "name": model.id,
        "model": model.id,
        "description": model.description,
    }
    return type(model.planner_class, (LearnedPlanner,), namespace)


#: One planner class per learned model, by model id; each is also a name of this module (its entry point's target).
PLANNER_CLASSES: dict[str, type[LearnedPlanner]] = {model.id: _planner_class(model) for model in MODELS.values()}
globals().update({cls.__name__: cls for cls in PLANNER_CLASSES.values()})
