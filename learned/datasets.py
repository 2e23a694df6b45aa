"""Expert datasets: maps from a generator, goals and rover starts, and exact labels from Dijkstra.

For each map and goal the dataset keeps the cost-to-go of every cell, the
8-bit mask of all optimal actions (ties kept), a canonical label (the
lowest-index optimal action, as the paper's single-label accuracy needs) and
reachability -- all from :func:`planners.dijkstra.cost_to_go`, the exact
search every planner is scored against.

Reproducibility: map ``i`` uses seeds derived from ``SeedSequence(seed,
spawn_key=(i, attempt))`` only (one of the streams :mod:`planners.seeds`
names), so the arrays are byte-identical whatever the number of workers.  A
map whose free space cannot host the requested queries (no connected pair of
free cells, or no start within the distance band) is redrawn with the next
``attempt``; the seed actually used is stored per map
(``map_seed``), so ``terrain.make(generator, seed=map_seed[i], **params)``
rebuilds it.  Goals are drawn uniformly from the largest connected free
region (under the move rule, 4-connected free cells are exactly the mutually
reachable ones), starts uniformly from the cells that reach the goal.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import terrain
from planners.child_processes import usable_cpus
from planners.dijkstra import cost_to_go
from planners.seeds import SPLIT_STREAM, int_seed, stream
from planners.versions import roverbench_version
from terrain import ACTION_NAMES, Terrain

from . import storage
from .progress import Progress
from .storage import DatasetCorruptError, DatasetError

FORMAT = "roverbench-expert-dataset"
FORMAT_VERSION = 1
#: Redraws of a map (and of a goal within a map) before a build gives up.
MAX_ATTEMPTS = 100
GOAL_TRIES = 16
TRAIN, TEST = 0, 1
#: 1/7 of the maps, chosen by a seeded permutation, are the test split (as in the paper).
TEST_FRACTION = 1 / 7


@dataclass(frozen=True)
class DatasetConfig:
    """What to build: generator and parameters, how many maps, goals per map and starts per goal.

    ``start_band`` restricts starts to cells whose optimal cost to the goal
    lies in ``[low, high]`` (cost units: cells on a uniform grid).
    """

    generator: str
    params: dict = field(default_factory=dict)
    maps: int = 1
    goals_per_map: int = 1
    starts_per_goal: int = 8
    start_band: tuple[float, float] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.params, dict):
            raise DatasetError(f"params must be a dict of generator parameters; got {self.params!r}")
        for name in ("maps", "goals_per_map"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise DatasetError(f"{name} must be a positive integer; got {value!r}")
        if (
            isinstance(self.starts_per_goal, bool)
            or not isinstance(self.starts_per_goal, (int, np.integer))
            or self.starts_per_goal < 0
        ):
            raise DatasetError(f"starts_per_goal must be a non-negative integer; got {self.starts_per_goal!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise DatasetError(f"seed must be a non-negative integer; got {self.seed!r}")
        if self.start_band is not None:
            band = tuple(self.start_band)
            if len(band) != 2 or not 0 <= band[0] <= band[1] or not np.isfinite(band[0]):
                raise DatasetError(f"start_band must be (low, high) with 0 <= low <= high; got {self.start_band!r}")
            object.__setattr__(self, "start_band", (float(band[0]), float(band[1])))
        if self.generator not in terrain.available_generators():
            terrain.make(self.generator, seed=0)  # raises with suggestions


#: Four MovingAI maps, one per benchmark family (random, rooms, streets, Dragon Age), pinned by the sha256 of their files.
MOVINGAI_FOUR = {
    "32room_000.map": "57fe06dadf5caa09c45e823521fc548398a1ebcc1c7dd89ffcee049146b88db9",
    "Berlin_0_512.map": "668bc902c07623fa2d0863247b7c2c1b44669868e05f10bcf84ba86ac8537b47",
    "den312d.map": "1b3d72a358329a9a37d0aed62ad2668ee7882c4c745c73dc8b4f5d75493c79c4",
    "random512-25-0.map": "a6643b4c0792784611a4bcf69bb268e4b6e2c5e467a58bfdf0f8c184189b2769",
}

#: The paper's two datasets, the 25-degree rover variant, crops of real maps, and small ones for tests and CI.
PRESETS: dict[str, DatasetConfig] = {
    "paper-grid64": DatasetConfig("grid-rects-v1", {"size": 64}, maps=10_000, goals_per_map=1, starts_per_goal=8),
    "paper-mars128": DatasetConfig(
        "mars-synth-v1", {"size": 128, "max_slope_deg": 10.0}, maps=10_000, goals_per_map=1, starts_per_goal=8
    ),
    "mars128-rover25": DatasetConfig(
        "mars-synth-v1", {"size": 128, "max_slope_deg": 25.0}, maps=10_000, goals_per_map=1, starts_per_goal=8
    ),
    "vin-grid16": DatasetConfig("grid-vin-v1", {"size": 16}, maps=5_000, goals_per_map=4, starts_per_goal=8),
    "movingai64": DatasetConfig(
        "movingai-crops-v1", {"size": 64, "files": MOVINGAI_FOUR}, maps=1_400, goals_per_map=1, starts_per_goal=8
    ),
    "tiny-grid16": DatasetConfig("grid-rects-v1", {"size": 16}, maps=42, goals_per_map=2, starts_per_goal=4),
    "tiny-mars64": DatasetConfig(
        "mars-synth-v1", {"size": 64, "max_slope_deg": 10.0}, maps=14, goals_per_map=2, starts_per_goal=4
    ),
}


def preset(name: str, **overrides: object) -> DatasetConfig:
    """A preset by name, with fields (``maps``, ``seed``, ...) replaced."""
    if name not in PRESETS:
        raise DatasetError(f"unknown dataset preset {name!r}; known: {', '.join(PRESETS)}")
    return replace(PRESETS[name], **overrides)


# ------------------------------------------------------------------ one map


@dataclass(frozen=True)
class MapLabels:
    """Everything the dataset stores for one map."""

    map_seed: int
    terrain: Terrain
    goal: np.ndarray  # (G, 2) int32
    start: np.ndarray  # (G, K, 2) int32
    cost_to_go: np.ndarray  # (G, h, w) float64, inf = unreachable
    action_mask: np.ndarray  # (G, h, w) uint8
    label: np.ndarray  # (G, h, w) int8, -1 = no action (goal, obstacle, unreachable)
    reachable: np.ndarray  # (G, h, w) bool


def _seeds(seed: int, index: int, attempt: int) -> tuple[int, np.random.Generator]:
    """(terrain seed, sampling generator) of one map attempt, from the dataset seed alone."""
    terrain_seq, sample_seq = stream(seed, index, attempt).spawn(2)
    return int_seed(terrain_seq, wide=True), np.random.default_rng(sample_seq)


def _pick(rng: np.random.Generator, candidates: np.ndarray, k: int) -> np.ndarray:
    return rng.choice(candidates, size=k, replace=len(candidates) < k)


def _label_goal(world: Terrain, goal: tuple[int, int], config: DatasetConfig, rng: np.random.Generator) -> tuple | None:
    field_ = cost_to_go(world, goal)
    costs = field_.cost
    candidates = field_.reachable.ravel().copy()
    candidates[goal[0] * world.shape[1] + goal[1]] = False
    if config.start_band is not None:
        low, high = config.start_band
        candidates &= (costs.ravel() >= low) & (costs.ravel() <= high)
    candidates = np.flatnonzero(candidates)
    if len(candidates) == 0:
        return None
    starts = _pick(rng, candidates, config.starts_per_goal)
    start = np.stack(np.unravel_index(starts, world.shape), axis=-1).astype(np.int32)
    return costs, field_.action_mask, field_.canonical_action, field_.reachable, start


def label_map(config: DatasetConfig, index: int) -> MapLabels:
    """Generate map ``index`` of a dataset and label all its goals (pure function of config and index)."""
    for attempt in range(MAX_ATTEMPTS):
        map_seed, rng = _seeds(config.seed, index, attempt)
        world = terrain.make(config.generator, seed=map_seed, **config.params)
        region = np.flatnonzero(terrain.largest_region(world.free))
        if len(region) < max(2, config.goals_per_map):  # goals are distinct cells of the region
            continue
        goals, per_goal = [], []
        for _ in range(config.goals_per_map):
            for _ in range(GOAL_TRIES):
                goal = int(_pick(rng, np.setdiff1d(region, goals, assume_unique=True), 1)[0])
                result = _label_goal(world, divmod(goal, world.shape[1]), config, rng)
                if result is not None:
                    goals.append(goal)
                    per_goal.append(result)
                    break
            else:
                break
        if len(per_goal) < config.goals_per_map:
            continue
        costs, masks, labels, reachable, starts = (np.stack(parts) for parts in zip(*per_goal))
        goal_cells = np.stack(np.unravel_index(np.array(goals), world.shape), axis=-1).astype(np.int32)
        return MapLabels(map_seed, world, goal_cells, starts, costs, masks, labels.astype(np.int8), reachable)
    raise DatasetError(
        f"{config.generator} with {config.params} gave no map able to hold {config.goals_per_map} goal(s)"
        f"{' with starts in ' + str(config.start_band) if config.start_band else ''} in {MAX_ATTEMPTS} attempts (map {index})"
    )


# -------------------------------------------------------------- the build


#: Every array of a dataset: its dtype and its dimensions, each named by the manifest field that sets it.
LAYOUT: dict[str, tuple[str, tuple[str | int, ...]]] = {
    "map_seed": ("<i8", ("counts.maps",)),
    "split": ("|u1", ("counts.maps",)),
    "cost": ("<f8", ("counts.maps", "grid.shape[0]", "grid.shape[1]")),
    "image": ("<f4", ("counts.maps", "image.shape[0]", "image.shape[1]", "image.shape[2]")),
    "goal": ("<i4", ("counts.maps", "counts.goals_per_map", 2)),
    "start": ("<i4", ("counts.maps", "counts.goals_per_map", "counts.starts_per_goal", 2)),
    "cost_to_go": ("<f8", ("counts.maps", "counts.goals_per_map", "grid.shape[0]", "grid.shape[1]")),
    "action_mask": ("|u1", ("counts.maps", "counts.goals_per_map", "grid.shape[0]", "grid.shape[1]")),
    "label": ("|i1", ("counts.maps", "counts.goals_per_map", "grid.shape[0]", "grid.shape[1]")),
    "reachable": ("|b1", ("counts.maps", "counts.goals_per_map", "grid.shape[0]", "grid.shape[1]")),
}


def _dimensions(maps: int, goals: int, starts: int, grid: tuple[int, ...], image: tuple[int, ...]) -> dict[str, int]:
    """The values of the manifest fields that :data:`LAYOUT` names."""
    dims = {"counts.maps": maps, "counts.goals_per_map": goals, "counts.starts_per_goal": starts}
    dims |= {f"grid.shape[{i}]": int(v) for i, v in enumerate(grid)} | {f"image.shape[{i}]": int(v) for i, v in enumerate(image)}
    return dims


def _shape(dims: dict[str, int], names: tuple[str | int, ...]) -> tuple[int, ...]:
    return tuple(dims[n] if isinstance(n, str) else n for n in names)


def _array_layout(config: DatasetConfig, probe: Terrain) -> dict[str, tuple[tuple[int, ...], str]]:
    dims = _dimensions(config.maps, config.goals_per_map, config.starts_per_goal, probe.shape, probe.image.shape)
    return {name: (_shape(dims, names), dtype) for name, (dtype, names) in LAYOUT.items()}


def split_assignment(maps: int, seed: int) -> np.ndarray:
    """0 (train) or 1 (test) per map: a seeded permutation, its first round(maps / 7) maps are test."""
    order = np.random.default_rng(stream(seed, SPLIT_STREAM)).permutation(maps)
    split = np.full(maps, TRAIN, dtype=np.uint8)
    split[order[: round(maps * TEST_FRACTION)]] = TEST
    return split


class _Writer:
    """Fills rows of the preallocated arrays; used in-process or once per worker process."""

    def __init__(self, directory: str, config: DatasetConfig, expected: tuple) -> None:
        self.config = config
        self.expected = expected
        self.arrays = {name: np.load(Path(directory) / f"{name}.npy", mmap_mode="r+", allow_pickle=False) for name in _PER_MAP}

    def write(self, indices: range) -> int:
        for i in indices:
            labels = label_map(self.config, i)
            world = labels.terrain
            found = (world.shape, world.image.shape, world.cell_px, world.meters_per_cell)
            if found != self.expected:
                raise DatasetError(f"{self.config.generator} map {i} has layout {found}, map 0 had {self.expected}")
            self.arrays["map_seed"][i] = labels.map_seed
            self.arrays["cost"][i] = world.cost
            self.arrays["image"][i] = world.image
            for name in ("goal", "start", "cost_to_go", "action_mask", "label", "reachable"):
                self.arrays[name][i] = getattr(labels, name)
        for array in self.arrays.values():
            array.flush()
        return len(indices)


#: Suffix of the scratch directory a build writes into before renaming it to its output.
PARTIAL_SUFFIX = ".partial"
_PER_MAP = ("map_seed", "cost", "image", "goal", "start", "cost_to_go", "action_mask", "label", "reachable")
_worker: _Writer | None = None


def _init_worker(directory: str, config: DatasetConfig, expected: tuple) -> None:
    global _worker
    _worker = _Writer(directory, config, expected)


def _work(bounds: tuple[int, int]) -> int:
    if _worker is None:
        raise RuntimeError("dataset worker used before its initializer ran")
    return _worker.write(range(*bounds))


def _chunks(maps: int, workers: int) -> list[tuple[int, int]]:
    size = max(1, min(256, maps // (8 * workers)))
    return [(start, min(maps, start + size)) for start in range(0, maps, size)]


#: ``fill``'s last argument, ``add(n)``: n more maps are written (``add(0)`` says the workers have started).
MapCounter = Callable[[int], None]


def _map_counter(progress: Progress | None, label: str, total: int) -> MapCounter:
    """Counts the maps written and reports the running count to ``progress`` (when there is one)."""
    done = 0

    def add(n: int) -> None:
        nonlocal done
        done += n
        if progress:
            progress(label, done, total, "")

    return add


def _run(directory: Path, config: DatasetConfig, expected: tuple, workers: int, add: MapCounter) -> None:
    chunks = _chunks(config.maps, workers)
    if workers == 1:
        writer = _Writer(str(directory), config, expected)
        add(0)
        for bounds in chunks:
            add(writer.write(range(*bounds)))
        return
    # fork (Linux) starts workers at once, at the first submit; the first
    # report comes after it, so a progress bar's thread starts after the fork.
    # A worker that dies breaks the executor with an error instead of hanging the build.
    context = multiprocessing.get_context("fork" if sys.platform == "linux" else "spawn")
    initargs = (str(directory), config, expected)
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker, initargs=initargs) as pool:
        futures = [pool.submit(_work, bounds) for bounds in chunks]
        try:
            add(0)
            for done in as_completed(futures):
                add(done.result())
        except BaseException:
            pool.shutdown(cancel_futures=True)
            raise


def build_dataset(
    config: DatasetConfig,
    out: str | Path,
    *,
    workers: int | None = None,
    progress: Progress | None = None,
    preset_name: str | None = None,
    fill: Callable[[Path, DatasetConfig, tuple, int, MapCounter], None] | None = None,
) -> Dataset:
    """Generate, label and store a dataset in the new directory ``out``; returns it opened.

    The arrays are written into ``<out>.partial`` and the directory is renamed
    to ``out`` once its manifest is written, so a build that is killed (even
    with SIGKILL) leaves no half dataset under ``out``; the next build removes
    the stale ``.partial`` and starts again -- only when its build marker shows
    that a build made it (:func:`learned.storage.claim_scratch`): a
    ``.partial`` holding anything else is refused, never deleted.
    ``workers`` defaults to every usable CPU (a build has no timings to
    protect); ``progress`` (:data:`learned.progress.Progress`) is told the
    number of maps written as it grows.
    """
    workers = usable_cpus() if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise DatasetError(f"workers must be a positive integer; got {workers!r}")
    workers = min(workers, config.maps)
    started = time.perf_counter()
    directory = Path(out)
    if directory.resolve() in (Path.cwd(), *Path.cwd().parents):
        raise DatasetError(f"{out!s}: holds the working directory; name a new directory for the dataset")
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise DatasetError(f"{directory}: already exists and is not an empty directory; choose a new output directory")
    scratch = directory.with_name(directory.name + PARTIAL_SUFFIX)
    lock = storage.claim_scratch(scratch, LAYOUT)
    try:
        return _build(config, directory, scratch, workers, progress, preset_name, fill or _run, started)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)  # our own scratch directory: no half-built dataset is left behind
        raise
    finally:
        os.close(lock)


def _build(config: DatasetConfig, directory: Path, scratch: Path, workers: int, progress: Progress | None,
           preset_name: str | None, fill: Callable[[Path, DatasetConfig, tuple, int, MapCounter], None],
           started: float) -> Dataset:  # fmt: skip
    probe = label_map(config, 0).terrain
    config = replace(config, params=probe.spec["params"])  # every map is made from the parameters the manifest records
    layout = _array_layout(config, probe)
    split = split_assignment(config.maps, config.seed)
    arrays = storage.allocate(scratch, layout)
    arrays["split"][:] = split
    del arrays
    expected = (probe.shape, probe.image.shape, probe.cell_px, probe.meters_per_cell)
    fill(scratch, config, expected, workers, _map_counter(progress, f"{config.generator} x{config.maps}", config.maps))
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "roverbench_version": roverbench_version(),
        "preset": preset_name,
        "generator": {
            "id": config.generator,
            "params": probe.spec["params"],
            "description": terrain.available_generators()[config.generator],
        },
        "seed": int(config.seed),
        "seeding": "map i, attempt a: SeedSequence(seed, spawn_key=(i, a)).spawn(2) -> (terrain seed, goal/start sampler)",
        "counts": {
            "maps": config.maps,
            "goals_per_map": config.goals_per_map,
            "starts_per_goal": config.starts_per_goal,
            "samples": config.maps * config.goals_per_map,
        },
        "start_band": list(config.start_band) if config.start_band else None,
        "grid": {"shape": list(probe.shape), "cell_px": probe.cell_px, "meters_per_cell": probe.meters_per_cell},
        "image": {"shape": list(probe.image.shape), "channels": probe.spec.get("channels", ["obstacles"])},
        "split": {
            "rule": "seeded permutation of the maps; the first round(maps/7) are test",
            "codes": {"train": TRAIN, "test": TEST},
            "train": int(np.sum(split == TRAIN)),
            "test": int(np.sum(split == TEST)),
        },
        "labels": {
            "source": "planners.dijkstra.cost_to_go (exact, fixed-point integer Dijkstra)",
            "actions": list(ACTION_NAMES),
            "action_mask": "bit a set where action a starts an optimal path; 0 at the goal and unreachable cells",
            "label": "lowest-index optimal action, -1 where there is none",
            "cost_to_go": "optimal path cost to the goal; inf where unreachable",
        },
        "build_seconds": round(time.perf_counter() - started, 3),
        "workers": workers,
    }
    storage.finalize(scratch, layout, manifest)
    if directory.is_dir():
        directory.rmdir()  # empty (checked above); os.replace needs it gone
    os.replace(scratch, directory)
    os.remove(directory / storage.BUILD_MARKER)
    return Dataset(directory)


# -------------------------------------------------------------- reading


@dataclass(frozen=True)
class Sample:
    """One map of a dataset with its G goals, read and verified."""

    index: int
    map_seed: int
    split: str
    terrain: Terrain
    goal: np.ndarray
    start: np.ndarray
    cost_to_go: np.ndarray
    action_mask: np.ndarray
    label: np.ndarray
    reachable: np.ndarray


class Dataset:
    """An expert dataset opened lazily: the manifest and headers are read, arrays memory-mapped.

    ``dataset[i]`` returns map i as a :class:`Sample` after verifying the
    checksum blocks it lies in; ``array(name)`` is the bare memory map for
    bulk use (checked for size and header, verified by :meth:`verify`).
    """

    def __init__(self, directory: str | Path) -> None:
        self.store = storage.ArrayStore(directory)
        self.manifest = self.store.manifest
        if self.manifest.get("format") != FORMAT:
            raise DatasetError(f"{directory}: not an expert dataset (format {self.manifest.get('format')!r})")
        if self.manifest.get("format_version") != FORMAT_VERSION:
            raise DatasetError(
                f"{directory}: dataset format version {self.manifest.get('format_version')!r}; this roverbench reads {FORMAT_VERSION}"
            )
        missing = set(LAYOUT) - set(self.store.names)
        if missing:
            raise DatasetCorruptError(f"{directory}: manifest lists no array {', '.join(sorted(missing))}")
        _check_manifest(self.store)
        counts = self.manifest["counts"]
        self.maps, self.goals_per_map, self.starts_per_goal = counts["maps"], counts["goals_per_map"], counts["starts_per_goal"]
        grid = self.manifest["grid"]
        self.grid_shape, self.cell_px, self.meters_per_cell = tuple(grid["shape"]), grid["cell_px"], grid["meters_per_cell"]
        self.image_shape = tuple(self.manifest["image"]["shape"])
        self._check_cells_on_grid()

    def _check_cells_on_grid(self) -> None:
        """Every goal and start lies on the grid: a re-signed manifest passes every checksum, so values are checked too."""
        h, w = self.grid_shape
        for name in ("goal", "start"):
            cells = self.store.rows(name, 0, self.maps).reshape(self.maps, -1, 2)
            outside = (cells < 0).any(axis=2) | (cells[..., 0] >= h) | (cells[..., 1] >= w)
            if outside.any():
                m, i = np.argwhere(outside)[0]
                raise DatasetCorruptError(
                    f"{self.directory}: {name} cell {tuple(cells[m, i].tolist())} of map {m} lies outside the {h}x{w} grid"
                )

    @property
    def directory(self) -> Path:
        return self.store.directory

    def __len__(self) -> int:
        return self.maps

    def __iter__(self) -> Iterator[Sample]:
        return (self[i] for i in range(self.maps))

    def array(self, name: str) -> np.ndarray:
        return self.store.raw(name)

    def __getitem__(self, index: int) -> Sample:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise TypeError(f"dataset index must be an integer; got {index!r}")
        i = int(index) + (self.maps if index < 0 else 0)
        if not 0 <= i < self.maps:
            raise IndexError(f"map {index} outside a dataset of {self.maps} maps")
        row = {name: self.store.rows(name, i)[0] for name in (*_PER_MAP, "split")}
        for g, (goal, starts) in enumerate(zip(row["goal"], row["start"])):
            if not np.isfinite(row["cost"][goal[0], goal[1]]):
                raise DatasetCorruptError(f"{self.directory}: goal {tuple(goal.tolist())} of map {i} is an obstacle")
            stuck = ~row["reachable"][g][starts[:, 0], starts[:, 1]]
            if stuck.any():
                raise DatasetCorruptError(
                    f"{self.directory}: start {tuple(starts[np.argmax(stuck)].tolist())} of map {i}, goal {g} cannot reach its goal"
                )
        world = Terrain(
            row["cost"],
            row["image"],
            cell_px=self.cell_px,
            meters_per_cell=self.meters_per_cell,
            spec=self.map_spec(int(row["map_seed"])),
        )
        return Sample(
            index=i,
            map_seed=int(row["map_seed"]),
            split="test" if row["split"] == TEST else "train",
            terrain=world,
            **{name: row[name] for name in ("goal", "start", "cost_to_go", "action_mask", "label", "reachable")},
        )

    def map_spec(self, map_seed: int) -> dict:
        generator = self.manifest["generator"]
        return {"generator": generator["id"], "params": generator["params"], "seed": map_seed}

    def regenerate(self, index: int) -> Terrain:
        """Map ``index`` rebuilt from its generator and stored seed (independent of the stored arrays)."""
        spec = self.map_spec(int(self.array("map_seed")[index]))
        return terrain.make(spec["generator"], seed=spec["seed"], **spec["params"])

    def indices(self, split: str) -> np.ndarray:
        """Map indices of the ``"train"`` or ``"test"`` split."""
        if split not in ("train", "test"):
            raise DatasetError(f"split must be 'train' or 'test'; got {split!r}")
        codes = self.store.rows("split", 0, self.maps)
        if not np.isin(codes, (TRAIN, TEST)).all():
            raise DatasetCorruptError(f"{self.directory}: array 'split' holds codes other than {TRAIN} (train) and {TEST} (test)")
        return np.flatnonzero(codes == (TEST if split == "test" else TRAIN))

    def verify(self) -> None:
        """Hash every array file against the manifest (reads everything once)."""
        self.store.verify()


def _is_count(value: object, least: int = 0) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= least


def _manifest_field(store: storage.ArrayStore, name: str, valid: Callable[[object], bool], what: str) -> Any:
    """The manifest's dotted field ``name``, or a DatasetCorruptError naming it."""
    value: Any = store.manifest
    for part in name.split("."):
        if not isinstance(value, dict) or part not in value:
            raise DatasetCorruptError(f"{store.directory}: manifest field {name!r} is missing")
        value = value[part]
    if not valid(value):
        raise DatasetCorruptError(f"{store.directory}: manifest field {name!r} must be {what}; got {value!r:.60}")
    return value


def _check_manifest(store: storage.ArrayStore) -> None:
    """The manifest's fields against their schema, and the arrays against the shapes those fields give.

    An edited manifest (counts, grid, goals per map, starts per goal) is caught
    here, naming the field, before any array is used with the wrong shape.
    """
    maps = _manifest_field(store, "counts.maps", lambda v: _is_count(v, 1), "a positive integer")
    goals = _manifest_field(store, "counts.goals_per_map", lambda v: _is_count(v, 1), "a positive integer")
    starts = _manifest_field(store, "counts.starts_per_goal", _is_count, "a non-negative integer")
    grid = _manifest_field(
        store,
        "grid.shape",
        lambda v: isinstance(v, list) and len(v) == 2 and all(_is_count(n, 1) for n in v),
        "[rows, cols], positive integers",
    )
    cell_px = _manifest_field(store, "grid.cell_px", lambda v: _is_count(v, 1), "a positive integer")
    _manifest_field(
        store,
        "grid.meters_per_cell",
        lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < float("inf")),
        "null or a positive number",
    )
    pixels = [grid[0] * cell_px, grid[1] * cell_px]
    image = _manifest_field(
        store,
        "image.shape",
        lambda v: isinstance(v, list) and len(v) == 3 and _is_count(v[0], 1) and v[1:] == pixels,
        f"[channels, {pixels[0]}, {pixels[1]}] (grid.shape x grid.cell_px pixels)",
    )
    _manifest_field(
        store, "image.channels", lambda v: isinstance(v, list) and all(isinstance(c, str) for c in v), "a list of names"
    )
    _manifest_field(store, "generator.id", lambda v: isinstance(v, str), "a generator id")
    _manifest_field(store, "generator.params", lambda v: isinstance(v, dict), "an object of generator parameters")
    _manifest_field(store, "preset", lambda v: v is None or isinstance(v, str), "null or a preset name")
    _manifest_field(store, "seed", _is_count, "a non-negative integer")
    _manifest_field(store, "roverbench_version", lambda v: isinstance(v, str), "a version string")
    dims = _dimensions(maps, goals, starts, grid, image)
    for name, (dtype, axes) in LAYOUT.items():
        entry = store.entry(name)
        if entry["dtype"] != dtype or len(entry["shape"]) != len(axes):
            raise DatasetCorruptError(
                f"{store.directory}: array {name!r} is {entry['dtype']} {entry['shape']}; a dataset stores a {dtype} array of "
                f"shape ({', '.join(map(str, axes))})"
            )
        for axis, size in zip(axes, entry["shape"]):
            expected = dims[axis] if isinstance(axis, str) else axis
            if size != expected:
                where = f"manifest field {axis!r} is {expected}" if isinstance(axis, str) else f"it needs {expected} there"
                raise DatasetCorruptError(f"{store.directory}: array {name!r} has shape {entry['shape']} but the {where}")
    _manifest_field(store, "counts.samples", lambda v: v == maps * goals, f"counts.maps x counts.goals_per_map = {maps * goals}")
    train = _manifest_field(store, "split.train", _is_count, "a non-negative integer")
    _manifest_field(
        store, "split.test", lambda v: _is_count(v) and train + v == maps, f"counts.maps - split.train = {maps - train}"
    )


def open_dataset(directory: str | Path) -> Dataset:
    """Open a dataset directory lazily (reads the manifest and the .npy headers only)."""
    return Dataset(directory)


def goal_image(grid_shape: tuple[int, int], goal: tuple[int, int], cell_px: int = 1) -> np.ndarray:
    """The target image a network is given: 1 on the goal cell's pixels, 0 elsewhere (float32)."""
    image = np.zeros((grid_shape[0] * cell_px, grid_shape[1] * cell_px), dtype=np.float32)
    image[goal[0] * cell_px : (goal[0] + 1) * cell_px, goal[1] * cell_px : (goal[1] + 1) * cell_px] = 1.0
    return image


def describe(dataset: Dataset) -> dict:
    """The manifest's summary fields (no checksums) and the size on disk, for ``compare dataset info``."""
    summary = {key: value for key, value in dataset.manifest.items() if key != "arrays"}
    summary["arrays"] = {
        name: {"dtype": entry["dtype"], "shape": entry["shape"], "bytes": entry["header_bytes"] + entry["data_bytes"]}
        for name, entry in dataset.manifest["arrays"].items()
    }
    return summary


__all__ = [
    "PRESETS",
    "Dataset",
    "DatasetConfig",
    "DatasetCorruptError",
    "DatasetError",
    "MapLabels",
    "Sample",
    "build_dataset",
    "describe",
    "goal_image",
    "label_map",
    "open_dataset",
    "preset",
    "split_assignment",
]
