"""Expert datasets built on a Ray cluster, byte for byte the dataset a local build writes.

Ray tasks label chunks of maps with :func:`learned.datasets.label_map` (a
pure function of the configuration and the map index) and return the rows;
the driver writes them into the build's arrays, so no node other than the
driver needs the output directory, and the arrays -- hence the content hash
-- are those of a local build.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from compare.execution.ray_cluster import cluster_cpus, import_ray, session
from learned.datasets import Dataset, DatasetConfig, DatasetError, MapCounter, build_dataset, label_map
from learned.progress import Progress

#: The per-map arrays of a dataset, as :func:`label_rows` returns them.
ROWS = ("map_seed", "cost", "image", "goal", "start", "cost_to_go", "action_mask", "label", "reachable")
#: Chunk of maps per Ray task; small enough to keep every CPU busy, large enough that scheduling is noise.
CHUNK_MAPS = 16


def label_rows(config: DatasetConfig, start: int, stop: int, expected: tuple) -> dict[str, np.ndarray]:
    """Maps ``start`` to ``stop`` labelled, stacked by array; a map whose layout differs from map 0's is an error."""
    maps = [label_map(config, i) for i in range(start, stop)]
    for i, labels in zip(range(start, stop), maps):
        world = labels.terrain
        found = (world.shape, world.image.shape, world.cell_px, world.meters_per_cell)
        if found != expected:
            raise DatasetError(f"{config.generator} map {i} has layout {found}, map 0 had {expected}")
    rows = {"map_seed": np.array([m.map_seed for m in maps]), "cost": np.stack([m.terrain.cost for m in maps]),
            "image": np.stack([m.terrain.image for m in maps])}  # fmt: skip
    for name in ("goal", "start", "cost_to_go", "action_mask", "label", "reachable"):
        rows[name] = np.stack([getattr(m, name) for m in maps])
    return rows


def fill_on_ray(directory: Path, config: DatasetConfig, expected: tuple, workers: int, add: MapCounter) -> None:
    """``build_dataset``'s fill step on Ray: ``workers`` chunks (one CPU each) in flight, rows written as they come."""
    ray = import_ray()
    task = ray.remote(num_cpus=1)(label_rows)
    arrays = {name: np.load(Path(directory) / f"{name}.npy", mmap_mode="r+", allow_pickle=False) for name in ROWS}
    chunks = iter([(start, min(config.maps, start + CHUNK_MAPS)) for start in range(0, config.maps, CHUNK_MAPS)])
    running: dict[object, tuple[int, int]] = {}
    try:
        add(0)
        while True:
            while len(running) < workers and (bounds := next(chunks, None)) is not None:
                running[task.remote(config, *bounds, expected)] = bounds
            if not running:
                break
            [ref], _ = ray.wait(list(running), num_returns=1)
            start, stop = running.pop(ref)
            try:
                rows = ray.get(ref)
            except ray.exceptions.RayTaskError as error:
                raise error.cause from None  # e.g. the DatasetError of a map, as a local build raises it
            for name, values in rows.items():
                arrays[name][start:stop] = values
            add(stop - start)
    except BaseException:
        for ref in running:
            ray.cancel(ref, force=True)
        raise
    for array in arrays.values():
        array.flush()


def build_on_ray(config: DatasetConfig, out: str | Path, *, workers: int | None, address: str | None,
                 progress: Progress | None = None, preset_name: str | None = None) -> Dataset:  # fmt: skip
    """``build_dataset`` with its maps labelled on Ray; ``workers`` None uses every CPU of the cluster."""
    with session(address, workers):
        return build_dataset(config, out, workers=workers or cluster_cpus(), progress=progress, preset_name=preset_name,
                             fill=fill_on_ray)  # fmt: skip
