"""Execute the teaching notebooks in place and store their outputs, so a reader browsing the repository sees them.

Run from the repository root, one notebook at a time, in a fresh kernel each::

    python tests/notebook_outputs.py              # all of docs/notebooks
    python tests/notebook_outputs.py 03_dbcnn     # the notebooks whose names start so

Each executed notebook records, in ``metadata["roverbench"]``, the hash of its
cell sources and the roverbench version that produced its outputs;
tests/test_notebooks.py recomputes the hash, so an edited cell whose outputs
were not re-executed fails the tests.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from planners.versions import roverbench_version

NOTEBOOKS = Path(__file__).parents[1] / "docs" / "notebooks"
COMMAND = "python tests/notebook_outputs.py"
CELL_TIMEOUT_S = 600


def notebook_paths() -> list[Path]:
    """Every teaching notebook, in reading order."""
    return sorted(NOTEBOOKS.glob("*.ipynb"))


def source_sha256(notebook: nbformat.NotebookNode) -> str:
    """Hash of the cells' kinds and sources, in order: what the stored outputs were computed from."""
    cells = [[cell.cell_type, cell.source] for cell in notebook.cells]
    return hashlib.sha256(json.dumps(cells, ensure_ascii=False).encode()).hexdigest()


def stored_stamp(notebook: nbformat.NotebookNode) -> dict:
    """The record written at execution: ``source_sha256`` and ``version`` (empty when never executed by this tool)."""
    return dict(notebook.metadata.get("roverbench", {}))


def execute(path: Path) -> float:
    """Run one notebook top to bottom in a fresh kernel, store its outputs and stamp; returns the seconds it took."""
    notebook = nbformat.read(path, as_version=4)
    started = time.perf_counter()
    client = NotebookClient(
        notebook,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        record_timing=False,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()
    notebook.metadata["roverbench"] = {"source_sha256": source_sha256(notebook), "version": roverbench_version()}
    nbformat.write(notebook, path)
    return time.perf_counter() - started


def main(prefixes: list[str]) -> None:
    """Execute the notebooks whose file names start with one of ``prefixes`` (all when none is given)."""
    os.environ.setdefault("PYTHONHASHSEED", "0")  # the kernels inherit it: set and dict orders repeat
    chosen = [p for p in notebook_paths() if not prefixes or p.name.startswith(tuple(prefixes))]
    if not chosen:
        sys.exit(f"no notebook in {NOTEBOOKS} starts with {', '.join(prefixes)}")
    for path in chosen:
        seconds = execute(path)
        print(f"{path.name}: executed in {seconds:.1f} s, {path.stat().st_size / 1024:.0f} KiB stored")


if __name__ == "__main__":
    main(sys.argv[1:])
