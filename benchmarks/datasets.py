"""Benchmarks for terrain generation, expert labels and dataset storage.

    python benchmarks/datasets.py labels      # paper-grid64: 10 000 maps of 64x64, labels + storage
    python benchmarks/datasets.py mars        # paper-mars128: 10 000 Mars scenes, generation + labels
    python benchmarks/datasets.py open DIR    # opening a stored dataset reads no array in full
    python benchmarks/datasets.py perception  # perceive(): obstacle precision/recall, gain sweep

Each prints a small table; the numbers in docs/performance.md come from
these commands.  Wall times are single runs of whole builds (minutes long),
and medians of repeated runs for the short steps.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import terrain
from learned.datasets import build_dataset, label_map, open_dataset, preset
from planners.dijkstra import cost_to_go


def _machine() -> str:
    from planners.child_processes import usable_cpus

    return f"{platform.processor() or platform.machine()}, {usable_cpus()} CPUs usable, Python {platform.python_version()}"


def _build(name: str, maps: int, workers: int, keep: str | None) -> dict:
    config = preset(name, maps=maps)
    root = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="roverbench-bench-")) / name
    started = time.perf_counter()
    data = build_dataset(config, root, workers=workers, preset_name=name)
    seconds = time.perf_counter() - started
    size = sum(p.stat().st_size for p in root.iterdir())
    result = {
        "preset": name,
        "maps": maps,
        "workers": workers,
        "seconds": round(seconds, 2),
        "maps_per_s": round(maps / seconds, 1),
        "bytes": size,
    }
    result["dir"] = str(root) if keep else None
    del data
    if not keep:
        shutil.rmtree(root.parent)
    return result


def _label_only(name: str, maps: int) -> dict:
    """Median seconds of one exact labelling (cost_to_go: search + all-ties masks) on pre-generated maps, one core."""
    config = preset(name, maps=maps)
    worlds = [label_map(config, i) for i in range(maps)]
    cost_to_go(worlds[0].terrain, tuple(int(v) for v in worlds[0].goal[0]))
    times = []
    for labels in worlds:
        goal = tuple(int(v) for v in labels.goal[0])
        started = time.perf_counter()
        field = cost_to_go(labels.terrain, goal)
        field.canonical_action  # noqa: B018  (part of the labels)
        times.append(time.perf_counter() - started)
    return {"preset": name, "maps": maps, "median_ms_per_goal": round(1e3 * statistics.median(times), 3)}


def _io_read_chars() -> int | None:
    try:
        for line in Path("/proc/self/io").read_text().splitlines():
            if line.startswith("rchar:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _open(directory: str, repeats: int) -> dict:
    """Time to open a dataset, bytes read by read() calls while opening, and the resident share of its data."""
    total = sum(p.stat().st_size for p in Path(directory).iterdir())
    times, reads = [], []
    for _ in range(repeats):
        before = _io_read_chars()
        started = time.perf_counter()
        data = open_dataset(directory)
        times.append(time.perf_counter() - started)
        after = _io_read_chars()
        if before is not None and after is not None:
            reads.append(after - before)
        del data
    data = open_dataset(directory)
    started = time.perf_counter()
    data[len(data) // 2]
    first_map = time.perf_counter() - started
    return {
        "dir": directory,
        "maps": data.maps,
        "dataset_bytes": total,
        "open_median_ms": round(1e3 * statistics.median(times), 2),
        "bytes_read_while_opening": int(statistics.median(reads)) if reads else None,
        "manifest_bytes": (Path(directory) / "manifest.json").stat().st_size,
        "first_verified_map_ms": round(1e3 * first_map, 2),
    }


def _perception(maps: int, gains: list[float]) -> list[dict]:
    rows = []
    for slope in (10.0, 25.0):
        worlds = [terrain.make("mars-synth-v1", seed=10_000 + i, max_slope_deg=slope) for i in range(maps)]
        for gain in gains:
            scores = [terrain.obstacle_recovery(w, terrain.perceive(w, max_slope_deg=slope, gain=gain)) for w in worlds]
            hits = sum(s["precision"] * s["flagged"] for s in scores)
            flagged = sum(s["flagged"] for s in scores)
            actual = sum(s["true_obstacles"] for s in scores)
            precision, recall = hits / max(flagged, 1), hits / max(actual, 1)
            rows.append(
                {
                    "max_slope_deg": slope,
                    "gain": gain,
                    "precision": round(precision, 3),
                    "recall": round(recall, 3),
                    "f1": round(2 * precision * recall / max(precision + recall, 1e-12), 3),
                    "true_obstacle_fraction": round(actual / sum(w.cost.size for w in worlds), 3),
                }
            )
    return rows


def _print(rows: list[dict] | dict) -> None:
    for row in rows if isinstance(rows, list) else [rows]:
        print(json.dumps(row))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    labels = sub.add_parser("labels", help="paper-grid64 build (generation + labels + storage) and label-only timing")
    labels.add_argument("--maps", type=int, default=10_000)
    labels.add_argument("--workers", type=int, default=2)
    labels.add_argument("--keep", default=None, help="Keep the dataset in this new directory (for `open`).")
    mars = sub.add_parser("mars", help="paper-mars128 build (generation + labels + storage)")
    mars.add_argument("--maps", type=int, default=10_000)
    mars.add_argument("--workers", type=int, default=2)
    mars.add_argument("--keep", default=None)
    opening = sub.add_parser("open", help="open a stored dataset: time, bytes read")
    opening.add_argument("dir")
    opening.add_argument("--repeats", type=int, default=21)
    perception = sub.add_parser("perception", help="perceive() against the slope-rule truth on mars-synth-v1")
    perception.add_argument("--maps", type=int, default=200)
    perception.add_argument("--gains", type=float, nargs="+", default=[1.4, 1.6, 1.8, 2.0, 2.2])
    args = parser.parse_args()
    print(json.dumps({"machine": _machine()}))
    if args.what == "labels":
        _print(_label_only("paper-grid64", 500))
        _print(_build("paper-grid64", args.maps, args.workers, args.keep))
    elif args.what == "mars":
        _print(_label_only("paper-mars128", 200))
        _print(_build("paper-mars128", args.maps, args.workers, args.keep))
    elif args.what == "open":
        _print(_open(args.dir, args.repeats))
    else:
        _print(_perception(args.maps, args.gains))


if __name__ == "__main__":
    main()
