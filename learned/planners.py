"""The learned planners: one forward pass per (map, goal), then greedy rollouts for every rover at once.

There is one planner class per row of :data:`learned.models.MODELS`, made
here from that row, and :class:`AStarLearnedMapPlanner`, which plans with
A* on the learned perception model's map; they join the registry through the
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

from planners.base import Planner, with_unplanned
from planners.plan import CODE, Budget, Plan, RoverBatch, Status
from terrain import Cell, Terrain
from terrain.moves import cells_free, drivable_length, path_cost

from .inputs import terrain_input
from .models import MODELS, PERCEPTION, VALUE_ITERATION_ARCHS, Model
from .rollout import failure_messages, greedy_actions, rollout
from .weights import LoadedNetwork, load_network, resolve, verify


def check_device(device: object) -> None:
    """Refuse a device string torch would not take, or one this machine lacks, importing torch only for a GPU."""
    text = str(device)
    kind, _, index = text.partition(":")
    if kind not in ("auto", "cpu", "cuda", "mps") or (index and not (kind == "cuda" and index.isdigit())) or text.endswith(":"):
        raise ValueError(f"device {device!r}: expected auto, cpu, cuda, cuda:N or mps")
    if kind in ("cuda", "mps"):
        import torch

        if kind == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device {text!r}: torch sees no CUDA device on this machine")
        if kind == "mps" and not torch.backends.mps.is_available():
            raise ValueError(f"device {text!r}: torch sees no Apple GPU (MPS) on this machine")


@dataclass(frozen=True, eq=False)
class _Forward:
    """What setup leaves for the rollouts: the map, the goal, Q and the greedy action of every cell."""

    terrain: Terrain
    goal: Cell
    q: np.ndarray  # (8, h, w) float32
    actions: np.ndarray  # (h, w) int64


class NetworkPlanner(Planner):
    """A planner that runs the network of ``model``: its weights and device, the network loaded once per image layout."""

    model: ClassVar[str] = ""

    def __init__(self, *, weights: str = "auto", device: str = "auto") -> None:
        # Checked here, so that a bad value stops a run before any work rather than failing every task.
        if str(weights) != "auto":
            verify(weights, self.model)
        check_device(device)
        self.weights = weights
        self._device = device
        self._networks: dict[tuple[int, int], LoadedNetwork] = {}

    # A planner must pickle (worker processes): drop the loaded networks, they reload on demand.
    def __getstate__(self) -> dict:
        return {**self.__dict__, "_networks": {}}

    @property
    def device(self) -> str:
        """The ``device`` hyperparameter as given (``auto``, ``cpu``, ``cuda``...)."""
        return self._device

    def _network(self, terrain: Terrain) -> LoadedNetwork:
        """(network, config, torch device) for this map's image channels and cell_px, loaded once per planner."""
        key = (int(terrain.image.shape[0]), int(terrain.cell_px))
        if key not in self._networks:
            self._networks[key] = self._prepared(load_network(self.weights, self.model, *key, device=self.device))
        return self._networks[key]

    def check_fits(self, terrain: Terrain) -> None:
        """Raise WeightsError unless this planner's weights run on maps like ``terrain`` (image channels, cell_px).

        The harness asks before any task starts, so weights made for another
        kind of map stop the run at once instead of failing each of its tasks.
        """
        resolve(self.weights, self.model, int(terrain.image.shape[0]), int(terrain.cell_px))

    def _prepared(self, loaded: LoadedNetwork) -> LoadedNetwork:
        """A freshly loaded network as this planner runs it; the hook for hyperparameters that change the network."""
        return loaded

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


class LearnedPlanner(NetworkPlanner):
    """Base of the learned policies; one subclass per model of the table (below) names its ``model``."""

    #: One forward pass and rollouts bounded by ``max_steps``, whatever the Budget says; a rollout makes its path move by move.
    tags = frozenset({"learned", "batched", "needs_weights", "ignores_budget", "path_prefix"})

    def __init__(self, *, weights: str = "auto", device: str = "auto", max_steps: int | None = None) -> None:
        super().__init__(weights=weights, device=device)
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 0):
            raise ValueError(f"max_steps must be a non-negative integer or None; got {max_steps!r}")
        self.max_steps = None if max_steps is None else int(max_steps)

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
        messages = failure_messages(cost, result)
        return RoverBatch.build(starts, result.codes, result.costs, result.bounds(), result.cells, messages=messages)

    def solve_prefix(self, state: _Forward, starts: np.ndarray, moves: int, seeds: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """Each rover's first ``moves`` moves: the same greedy rollout, stopped after them."""
        limit = moves if self.max_steps is None else min(moves, self.max_steps)
        result = rollout(state.terrain.cost, state.actions, state.goal, starts, limit)
        return result.bounds(), result.cells


class ValueIterationPlanner(LearnedPlanner):
    """Base of the VIN planner: a learned policy whose number of value iterations K can be changed at inference.

    K bounds how far value travels from the goal, one cell per iteration, so
    a VIN cannot plan a path longer than K moves: ``iterations`` trades
    forward-pass time for reach (docs/models.md measures it on mazes).
    ``None`` keeps the K the weights were trained with.
    """

    def __init__(
        self, *, weights: str = "auto", device: str = "auto", max_steps: int | None = None, iterations: int | None = None
    ) -> None:
        super().__init__(weights=weights, device=device, max_steps=max_steps)
        if iterations is not None and (isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1):
            raise ValueError(f"iterations must be a positive integer or None; got {iterations!r}")
        self.iterations = None if iterations is None else int(iterations)

    def _prepared(self, loaded: LoadedNetwork) -> LoadedNetwork:
        """The loaded VIN with K set to ``iterations``; its config says so too (the weights file keeps the trained K)."""
        if self.iterations is None:
            return loaded
        from .networks import run_vin_with

        return loaded._replace(config=run_vin_with(loaded.network, loaded.config, self.iterations))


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
    base = ValueIterationPlanner if model.arch in VALUE_ITERATION_ARCHS else LearnedPlanner
    return type(model.planner_class, (base,), namespace)


#: One planner class per learned model, by model id; each is also a name of this module (its entry point's target).
PLANNER_CLASSES: dict[str, type[LearnedPlanner]] = {model.id: _planner_class(model) for model in MODELS.values()}
globals().update({cls.__name__: cls for cls in PLANNER_CLASSES.values()})


#: The estimate's rule, chosen on the validation maps of the shipped weights' dataset (docs/models.md): of
#: thresholds 0.4-0.6 and risk weights 0-32, the highest validation success was 87.1 %; these are the smallest
#: risk within a point of it (86.5 %, against 73.1 % without a risk term).
DEFAULT_THRESHOLD = 0.5
DEFAULT_RISK = 16.0


@dataclass(frozen=True, eq=False)
class _Estimated:
    """What setup leaves: the true map (driven on, never planned on), the estimated one (goal free) and A*'s state on it."""

    truth: Terrain
    terrain: Terrain
    inner: Any


class AStarLearnedMapPlanner(NetworkPlanner):
    """Perceive, then plan: exact A* on the cost grid the learned perception model estimates from the image.

    The network (:mod:`learned.perception`) sees only the image, like the
    policies; A* plans on its estimate with the goal marked free.  A cell is
    an obstacle where the network's obstacle probability p exceeds
    ``threshold``; elsewhere its estimated cost is multiplied by
    ``1 + risk * doubt``, the doubt being the largest p of the cell and its
    four neighbours (``learned.perception.doubt``).  Like the policies'
    rollouts, each planned path is then driven on the true map: a path that
    enters a true obstacle, or cuts its corner, ends there as a COLLISION,
    and a path that arrives has its true cost.  A start the
    estimate blocks, or one it cuts off from the goal, gets NO_PLAN.
    """

    name = "astar-learned-map"
    model = PERCEPTION
    description = "exact A* on the cost grid a learned perception network estimates from the image (perceive, then plan)"
    tags = frozenset({"learned", "needs_weights"})

    def __init__(
        self, *, weights: str = "auto", device: str = "auto", threshold: float = DEFAULT_THRESHOLD, risk: float = DEFAULT_RISK
    ) -> None:
        from planners.astar import AStarPlanner

        super().__init__(weights=weights, device=device)
        for name, value in (("threshold", threshold), ("risk", risk)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ValueError(f"{name} must be a finite number; got {value!r}")
        if not 0 < threshold < 1 or risk < 0:
            raise ValueError(f"need 0 < threshold < 1 and risk >= 0; got threshold={threshold!r}, risk={risk!r}")
        self.threshold = threshold
        self.risk = risk
        self._astar = AStarPlanner()

    def estimated_costs(self, terrain: Terrain) -> np.ndarray:
        """The cost grid the network estimates from ``terrain``'s image alone (its costs are never read)."""
        from .perception import estimate_costs

        network, config, device = self._network(terrain)
        return estimate_costs(network, config, terrain.image[None], device, self.threshold, self.risk)[0]

    def estimated_map(self, terrain: Terrain, cost: np.ndarray | None = None) -> Terrain:
        """``terrain``'s image with the estimated cost grid (``cost``, or the network's estimate)."""
        cost = self.estimated_costs(terrain) if cost is None else cost
        return Terrain(cost, terrain.image, terrain.cell_px, terrain.meters_per_cell, {"estimated_by": PERCEPTION})

    def setup(self, terrain: Terrain, goal: Cell, budget: Budget, seed: int | None) -> _Estimated:
        from terrain.perception import with_free_goal

        estimate = self.estimated_map(terrain, with_free_goal(self.estimated_costs(terrain), goal))
        return _Estimated(terrain, estimate, self._astar.setup(estimate, goal, budget, seed))

    def solve_batch(self, state: _Estimated, starts: np.ndarray, budget: Budget, seeds: np.ndarray | None) -> RoverBatch:
        planned = cells_free(state.terrain.cost, starts)
        chosen_seeds = None if seeds is None else seeds[planned]
        solved = drive(state.truth.cost, self._astar.solve_batch(state.inner, starts[planned], budget, chosen_seeds))
        if planned.all():
            return solved
        return with_unplanned(starts, planned, solved, Status.NO_PLAN,
                              lambda r, c: f"the learned map marks the start {(r, c)} as an obstacle")  # fmt: skip


def drive(cost: np.ndarray, batch: RoverBatch) -> RoverBatch:
    """The batch of a plan on an estimated map, driven on the true map ``cost``: solved paths are cut before the
    first step that breaks the move rule there (COLLISION) or get their true cost; NO_PATH, a fact of the
    estimate only, becomes NO_PLAN."""
    codes, costs, messages = batch.codes.copy(), batch.costs.copy(), dict(batch.messages)
    kept = []
    for k in range(len(codes)):
        path = batch.points[batch.offsets[k] : batch.offsets[k + 1]]
        if codes[k] == CODE[Status.NO_PATH]:
            codes[k], messages[k] = CODE[Status.NO_PLAN], "the learned map shows no path to the goal"
        elif codes[k] == CODE[Status.SOLVED]:
            legal = drivable_length(cost, path)
            if legal < len(path):
                codes[k], costs[k] = CODE[Status.COLLISION], np.inf
                messages[k] = f"the path planned on the learned map is blocked at {tuple(int(v) for v in path[legal])}"
                path = path[:legal]
            else:
                costs[k] = path_cost(cost, path)
        kept.append(path)
    lengths = np.array([len(path) for path in kept], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    points = np.concatenate(kept) if kept else batch.points[:0]
    return RoverBatch.build(batch.starts, codes, costs, offsets, points, batch.expansions, batch.samples, messages=messages)
