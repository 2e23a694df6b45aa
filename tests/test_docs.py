"""The code in the documentation runs and says what it claims."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import planners

DOCS = Path(__file__).parents[1] / "docs"


def python_blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (DOCS / page).read_text(), flags=re.S)


def as_module(name: str, source: str) -> types.ModuleType:
    """Run documentation code as an importable module (the suite pickles planners)."""
    module = types.ModuleType(name)
    sys.modules[name] = module
    exec(compile(source, f"<{name}>", "exec"), module.__dict__)
    return module


def test_contract_example_planner_passes_the_suite():
    example = as_module("contract_example", python_blocks("contract.md")[0])
    for rows_first in (True, False):
        assert "check_unreachable_goal" in planners.check_planner(example.StraightDown(rows_first=rows_first))


def test_readme_python_example_runs(capsys):
    block = re.findall(r"```python\n(.*?)```", (DOCS.parent / "README.md").read_text(), flags=re.S)[0]
    exec(compile(block, "<README>", "exec"), {})
    assert "solved" in capsys.readouterr().out
