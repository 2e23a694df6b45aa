"""Training samples in memory: one row per (map, goal), read from an expert dataset or built from maps.

A row holds what the network sees (the image; the goal becomes a channel
in :mod:`learned.inputs`) and what it is scored against: the optimal-action
mask (every tie), the canonical label, the map's cost grid (only for
rollouts: the move rule needs it; the network never sees it), the rover
starts and the optimal cost from each.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.dijkstra import cost_to_go
from planners.kernels.search import follow_actions
from terrain import Terrain

from .datasets import Dataset


@dataclass(frozen=True, eq=False)
class TrainingSet:
    """N samples of one map layout (same grid shape, channels and cell_px)."""

    images: np.ndarray  # (N, C, H, W) float32
    goals: np.ndarray  # (N, 2) int64
    action_mask: np.ndarray  # (N, h, w) uint8, 0 where unlabelled
    label: np.ndarray  # (N, h, w) int8, -1 where unlabelled
    cost: np.ndarray  # (N, h, w) float64 cost grid, for rollouts only
    starts: np.ndarray  # (N, K, 2) int64
    optimal: np.ndarray  # (N, K) float64 optimal cost from each start
    cell_px: int
    source: dict  # where the samples came from (dataset id, hash, split)

    #: The per-sample arrays, in field order: what a subset or a mixture slices or joins.
    ARRAYS = ("images", "goals", "action_mask", "label", "cost", "starts", "optimal")

    def __post_init__(self) -> None:
        n = len(self.images)
        for name in self.ARRAYS[1:]:
            if len(getattr(self, name)) != n:
                raise ValueError(f"TrainingSet.{name} has {len(getattr(self, name))} rows, images has {n}")

    def __len__(self) -> int:
        return len(self.images)

    @property
    def image_channels(self) -> int:
        return int(self.images.shape[1])

    @property
    def grid_shape(self) -> tuple[int, int]:
        return tuple(self.cost.shape[1:])  # type: ignore[return-value]

    def subset(self, rows: np.ndarray | slice) -> TrainingSet:
        return TrainingSet(**{f: getattr(self, f)[rows] for f in self.ARRAYS}, cell_px=self.cell_px, source=self.source)

    def expert_path_cells(self) -> np.ndarray:
        """(N, h, w) bool: cells on the canonical optimal path from each stored start (the paper's training cells)."""
        on_path = np.zeros(self.label.shape, dtype=bool)
        for i in range(len(self)):
            for start in self.starts[i]:
                path = follow_actions(self.action_mask[i], int(start[0]), int(start[1]))
                on_path[i, path[:, 0], path[:, 1]] = True
        return on_path & (self.action_mask != 0)


def concatenate(parts: Sequence[TrainingSet]) -> TrainingSet:
    """One set of the samples of ``parts`` (same grid shape, channels and cell_px), in order: a mixture of datasets."""
    if len(parts) == 1:
        return parts[0]
    layouts = {(data.grid_shape, data.images.shape[1:], data.cell_px) for data in parts}
    if len(layouts) > 1:
        raise ValueError(f"a mixture needs samples of one layout (grid shape, image shape, cell_px); got {sorted(layouts)}")
    source = {
        "id": "mixture",
        "parts": [data.source for data in parts],
        "split": parts[0].source.get("split"),
        "maps": sum(data.source.get("maps", 0) for data in parts),
        "samples": sum(len(data) for data in parts),
    }
    arrays = {name: np.concatenate([getattr(data, name) for data in parts]) for name in TrainingSet.ARRAYS}
    return TrainingSet(**arrays, cell_px=parts[0].cell_px, source=source)


def dataset_hash(dataset: Dataset) -> str:
    """A content hash: sha256 over the name and sha256 of every array (build time and workers do not enter)."""
    arrays = dataset.manifest["arrays"]
    text = "\n".join(f"{name} {arrays[name]['sha256']}" for name in sorted(arrays))
    return hashlib.sha256(text.encode()).hexdigest()


def from_dataset(dataset: Dataset, split: str, max_maps: int | None = None, first_map: int = 0) -> TrainingSet:
    """The samples of one split (``"train"`` / ``"test"``), optionally only its first ``max_maps`` maps.

    ``first_map`` skips the maps of lower index: a dataset of the same preset
    and seed but fewer maps made exactly those, so scoring from its map count
    on leaves out every map a network trained on the smaller one has seen.
    Rows are read through the store's checksummed access, so damaged bytes fail here.
    """
    maps = dataset.indices(split)
    maps = maps[maps >= first_map]
    if max_maps is not None:
        maps = maps[:max_maps]
    return _samples_of_maps(dataset, maps, split)


def validation_count(maps: int, fraction: float) -> int:
    """Maps held out for validation: ``round(fraction * maps)``, at least 1 when ``fraction > 0``, always leaving 1 to train on."""
    if fraction <= 0 or maps < 2:
        return 0
    return min(max(1, round(fraction * maps)), maps - 1)


def training_splits(dataset: Dataset, validation: float, max_maps: int | None = None) -> dict[str, TrainingSet]:
    """``train``, ``validation`` (when ``validation > 0``) and ``test`` samples of an expert dataset.

    Validation is the last ``validation`` fraction of the (first ``max_maps``)
    training-split maps: whole maps, drawn from the same distribution as the
    training maps and, like the test maps, never trained on.
    """
    train, held_out = _training_maps(dataset, validation, max_maps)
    splits = {"train": _samples_of_maps(dataset, train, "train")}
    if len(held_out):
        splits["validation"] = _samples_of_maps(dataset, held_out, "validation")
    splits["test"] = from_dataset(dataset, "test")
    return splits


def held_out_split(dataset: Dataset, split: str, validation: float = 0.1, max_maps: int | None = None) -> TrainingSet:
    """The samples of a split no training pass sees: ``test``, or ``validation`` as :func:`training_splits` holds it out.

    For scoring trained weights without loading the training maps; pass the
    ``validation`` and ``max_maps`` the weights were trained with (their
    sidecar's ``training`` record holds both), or the maps returned are
    another run's validation split.
    """
    if split == "test":
        return from_dataset(dataset, "test")
    if split != "validation":
        raise ValueError(f"a held-out split is 'test' or 'validation'; got {split!r}")
    held_out = _training_maps(dataset, validation, max_maps)[1]
    if not len(held_out):
        raise ValueError(f"{dataset.directory}: a validation fraction of {validation} holds out no maps")
    return _samples_of_maps(dataset, held_out, "validation")


def _training_maps(dataset: Dataset, validation: float, max_maps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(maps trained on, maps held out for validation): the last ``validation`` fraction of the first ``max_maps``."""
    maps = dataset.indices("train")
    if max_maps is not None:
        maps = maps[:max_maps]
    held_out = validation_count(len(maps), validation)
    return maps[: len(maps) - held_out], maps[len(maps) - held_out :]


def _samples_of_maps(dataset: Dataset, maps: np.ndarray, split: str) -> TrainingSet:
    """Every (map, goal) sample of the dataset maps ``maps`` (increasing indices), labelled ``split`` in its source."""
    if len(maps) == 0:
        raise ValueError(f"{dataset.directory}: the {split} split has no maps")
    arrays = {name: dataset.store.take(name, maps) for name in ("image", "cost", "goal", "start", "cost_to_go", "action_mask", "label")}
    g = dataset.goals_per_map
    goals = arrays["goal"].reshape(-1, 2).astype(np.int64)
    starts = arrays["start"].reshape(len(goals), -1, 2).astype(np.int64)
    ctg = arrays["cost_to_go"].reshape(len(goals), *dataset.grid_shape)
    optimal = np.take_along_axis(ctg.reshape(len(goals), -1), starts[:, :, 0] * dataset.grid_shape[1] + starts[:, :, 1], axis=1)
    manifest = dataset.manifest
    source = {
        "id": manifest.get("preset") or manifest["generator"]["id"],
        "generator": manifest["generator"]["id"],
        "sha256": dataset_hash(dataset),
        "split": split,
        "maps": len(maps),
        "samples": len(goals),
    }
    return TrainingSet(
        images=np.repeat(arrays["image"], g, axis=0),
        goals=goals,
        action_mask=arrays["action_mask"].reshape(len(goals), *dataset.grid_shape),
        label=arrays["label"].reshape(len(goals), *dataset.grid_shape),
        cost=np.repeat(arrays["cost"], g, axis=0),
        starts=starts,
        optimal=optimal,
        cell_px=dataset.cell_px,
        source=source,
    )


def from_maps(queries: Sequence[tuple[Terrain, tuple[int, int], np.ndarray]], source: dict | None = None) -> TrainingSet:
    """Samples labelled here with the exact Dijkstra, from (terrain, goal, starts (K, 2)) triples."""
    if not queries:
        raise ValueError("from_maps needs at least one (terrain, goal, starts) query")
    rows: dict[str, list] = {k: [] for k in TrainingSet.ARRAYS}
    cell_px = queries[0][0].cell_px
    for world, goal, starts in queries:
        if world.cell_px != cell_px or world.shape != queries[0][0].shape:
            raise ValueError("every map of a TrainingSet needs the same grid shape and cell_px")
        field = cost_to_go(world, goal)
        starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
        rows["images"].append(world.image)
        rows["goals"].append(goal)
        rows["action_mask"].append(field.action_mask)
        rows["label"].append(field.canonical_action)
        rows["cost"].append(world.cost)
        rows["starts"].append(starts)
        rows["optimal"].append(field.cost[starts[:, 0], starts[:, 1]])
    arrays = {k: np.stack(v) for k, v in rows.items()}
    arrays["goals"] = arrays["goals"].astype(np.int64)
    arrays["label"] = arrays["label"].astype(np.int8)
    return TrainingSet(**arrays, cell_px=cell_px, source=source or {"id": "in-memory", "samples": len(queries)})
