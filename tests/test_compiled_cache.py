"""Compiled kernels are cached on disk: a second process loads them instead of compiling."""

from __future__ import annotations

import json
import os
import subprocess
import sys

KERNELS = ("astar_expand", "dijkstra_expand", "two_queue_expand")
PROBE = (
    f"KERNELS = {KERNELS!r}\n"
    + """
import json
import planners, terrain
from planners.kernels import search
m = terrain.make("grid-random-v1", size=12, density=0.2, seed=1)
planners.make("astar").plan(m, (0, 0), (0, 0))
planners.make("dijkstra").plan(m, (0, 0), (0, 0))  # uniform: the two-queue search
weighted = terrain.make("grid-random-v1", size=12, density=0.2, cost_range=(1.0, 3.0), seed=1)
planners.make("dijkstra").plan(weighted, (0, 0), (0, 0))  # weighted: the heap
stats = {name: getattr(search, name).stats for name in KERNELS}
print(json.dumps({name: [sum(s.cache_hits.values()), sum(s.cache_misses.values())] for name, s in stats.items()}))
"""
)


def test_second_process_loads_kernels_from_the_cache(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # a fresh cache, as for a read-only install
    first, second = (
        subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=600) for _ in range(2)
    )
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    before = json.loads(first.stdout.strip().splitlines()[-1])
    after = json.loads(second.stdout.strip().splitlines()[-1])
    for name in KERNELS:
        assert before[name][1] >= 1, f"{name} was not compiled in the first process: {before}"
        assert after[name] == [1, 0], f"{name} was compiled again instead of loaded: {after}"
    assert any(tmp_path.rglob("*.nbi")), "nothing was written to NUMBA_CACHE_DIR"
