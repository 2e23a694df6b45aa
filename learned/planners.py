"""The learned planners: one forward pass per (map, goal), then greedy rollouts for every rover at once.

They join the registry through the ``roverbench.planners`` entry points,
like any plugin.  Importing this module does not import torch (listing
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
from .rollout import failure_messages, greedy_actions, rollout
from .weights import verify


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
    """Base of the learned planners; subclasses name their ``model``."""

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
        self._networks: dict[tuple[int, int], Any] = {}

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
        return replace(result, device=str(used[2])) if used else result

    def _network(self, terrain: Terrain) -> tuple[Any, Any, Any]:
        """(network, config, torch device) for this map's image channels and cell_px, loaded once per planner."""
        key = (int(terrain.image.shape[0]), int(terrain.cell_px))
        if key not in self._networks:
            from .networks import memory_format, network_from_weights, resolve_device
            from .weights import resolve

            found = resolve(self.weights, self.model, *key)
            device = resolve_device(self.device)
            network = network_from_weights(found).to(device, memory_format=memory_format(found.config))
            self._networks[key] = (network, found.config, device)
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


class DBCNNPlanner(LearnedPlanner):
    name = "dbcnn"
    model = "dbcnn"
    description = "DB-CNN (paper Table 3.1): one forward pass gives Q everywhere, greedy rollouts"


class DBCNNCoordPlanner(LearnedPlanner):
    name = "dbcnn-coord"
    model = "dbcnn-coord"
    description = "DB-CNN fed goal-relative coordinate channels too (so it sees where a distant goal is)"


class DBCNNCoordContextPlanner(LearnedPlanner):
    name = "dbcnn-coord-ctx"
    model = "dbcnn-coord-ctx"
    description = "dbcnn-coord plus a coarse context branch, so each cell sees the obstacles of the whole map"


class VINPlanner(LearnedPlanner):
    name = "vin"
    model = "vin"
    description = "Value Iteration Network (K recurrent value iterations), read out at every cell"


class ResNetPlanner(LearnedPlanner):
    name = "resnet"
    model = "resnet"
    description = "DB-CNN without branch one (local residual features only)"


class DCNNPlanner(LearnedPlanner):
    name = "dcnn"
    model = "dcnn"
    description = "ResNet with its residual layers replaced by plain convolutions"
