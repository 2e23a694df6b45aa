"""The teaching notebooks are stored with outputs, and those outputs come from their current cells.

CI also executes every notebook (nbmake); these checks say whether what a
reader sees without running them is what running them gives.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from notebook_outputs import COMMAND, notebook_paths, source_sha256, stored_stamp


def read(path: Path) -> nbformat.NotebookNode:
    return nbformat.read(path, as_version=4)


def refresh_hint(path: Path) -> str:
    """How to bring a notebook's stored outputs up to date: the end of every failure message."""
    return f"re-execute it with `{COMMAND} {path.stem}`"


def test_the_notebooks_are_found():
    assert notebook_paths(), "no notebook in docs/notebooks: the checks below would pass vacuously"


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_stored_outputs_come_from_the_current_cells(path: Path):
    notebook = read(path)
    stored = stored_stamp(notebook).get("source_sha256")
    assert stored is not None, f"{path.name} stores no hash of its cells; {refresh_hint(path)}"
    assert stored == source_sha256(notebook), f"{path.name}: its cells changed since its outputs were stored; {refresh_hint(path)}"


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_every_code_cell_ran_once_in_order_without_error(path: Path):
    code = [cell for cell in read(path).cells if cell.cell_type == "code"]
    counts = [cell.execution_count for cell in code]
    assert counts == list(range(1, len(code) + 1)), f"{path.name}: execution counts {counts}; {refresh_hint(path)}"
    errors = [i for i, cell in enumerate(code) if any(out.output_type == "error" for out in cell.outputs)]
    assert not errors, f"{path.name}: code cells {errors} stored an error; {refresh_hint(path)}"
