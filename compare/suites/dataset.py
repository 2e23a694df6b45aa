"""An expert dataset's split as a suite: ``compare run --suite DATASET_DIR``.

The learned planners are trained and scored on expert datasets
(:mod:`learned.datasets`); running every planner through the harness on the
*same* held-out maps, goals and starts makes their scores comparable with
the classical planners' under one store, one report and one time budget.
Nothing is sampled here: map i of the suite is the i-th map of the split,
its goals and starts are the stored ones, and each optimum is recomputed the
way the generated suites compute theirs (the path of the exact backward
Dijkstra, costed on the true map), so metrics mean the same in both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from compare.suites.map_modes import ORACLE
from compare.suites.queries import GoalQueries, QuerySamplingError, exact_optima
from planners.dijkstra import cost_to_go
from terrain import Terrain
from terrain.generators import map_family


class DatasetSuite:
    """The ``split`` ("test" by default) of the expert dataset in ``directory``, as a :class:`Suite`."""

    default_seed = 0
    default_map_mode = ORACLE

    def __init__(self, directory: str | Path, split: str = "test") -> None:
        from learned.datasets import open_dataset
        from learned.trainset import dataset_hash

        self.dataset = open_dataset(directory)
        self.split = split
        self.map_indices = self.dataset.indices(split)
        manifest = self.dataset.manifest
        name = manifest.get("preset") or manifest["generator"]["id"]
        self.sha256 = dataset_hash(self.dataset)
        self.id = f"dataset-{name}-{split}-{self.sha256[:8]}"  # two builds of one preset get distinct default results dirs
        self.description = f"the {split} split of an expert dataset ({name}, {len(self.map_indices)} maps)"
        self.default_maps = self.max_maps = len(self.map_indices)
        self.goals_per_map = self.dataset.goals_per_map
        self.rovers_per_goal = self.max_rovers = self.dataset.starts_per_goal

    def unavailable_reason(self) -> str:
        return "" if len(self.map_indices) else f"the dataset's {self.split} split has no maps"

    def family_of(self, index: int) -> str:
        """The generator's family label of the map (the source map of a MovingAI crop), else the generator id."""
        generator = self.dataset.manifest["generator"]
        seed = self.dataset.store.rows("map_seed", int(self.map_indices[self._check_index(index)]))[0]
        return map_family(generator["id"], generator["params"], int(seed))

    def terrain(self, index: int, seed: int) -> Terrain:
        """Map ``index`` of the split as stored (``seed`` is ignored: a dataset has one instance)."""
        return self.dataset[int(self.map_indices[self._check_index(index)])].terrain

    def queries(self, index: int, world: Terrain, seed: int, rovers: int) -> list[GoalQueries]:
        if rovers > self.max_rovers:
            raise QuerySamplingError(f"{self.id} stores {self.max_rovers} starts per goal; {rovers} rovers asked for")
        sample = self.dataset[int(self.map_indices[self._check_index(index)])]
        out = []
        for goal_cell, starts in zip(sample.goal, sample.start):
            goal = (int(goal_cell[0]), int(goal_cell[1]))
            field = cost_to_go(world, goal)
            starts = np.asarray(starts[:rovers], dtype=np.int64)
            out.append(GoalQueries(goal, starts, exact_optima(field, starts), np.zeros(len(starts), dtype=np.int64)))
        return out

    def record(self) -> dict:
        manifest = self.dataset.manifest
        return {
            "id": self.id,
            "source": "dataset",
            "dataset": {"preset": manifest.get("preset"), "generator": manifest["generator"], "sha256": self.sha256},
            "split": self.split,
            "goals_per_map": self.goals_per_map,
            "rovers_per_goal": self.rovers_per_goal,
        }

    def _check_index(self, index: int) -> int:
        if not 0 <= index < len(self.map_indices):
            raise QuerySamplingError(f"{self.id} has {len(self.map_indices)} maps; map {index} asked for")
        return index
