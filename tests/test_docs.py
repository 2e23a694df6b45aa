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


def test_cli_reference_matches_the_commands():
    from compare.cli.reference import current_block, reference_markdown

    page = (DOCS / "cli.md").read_text()
    assert current_block(page) == reference_markdown(), "docs/cli.md is stale: run python -m compare.cli.reference --write"


def test_suites_page_lists_every_suite_as_registered():
    from compare.suites.registry import available_suites

    page = (DOCS / "suites.md").read_text()
    for suite in available_suites().values():
        row = next((line for line in page.splitlines() if line.startswith(f"| `{suite.id}` |")), None)
        assert row is not None, f"docs/suites.md does not list {suite.id}"
        cells = [cell.strip() for cell in row.strip("|").split("|")]
        assert cells[3:6] == [str(suite.default_maps), str(suite.goals_per_map), str(suite.rovers_per_goal)], row
        assert all(f"`{family.generator}`" in cells[2] for family in suite.families), row
        assert cells[7] == suite.default_map_mode, row


def test_every_planner_list_in_the_docs_resolves():
    """A ``--planners`` example in README.md or docs/ names registered planners with parameters they take."""
    from compare.cli.specs import resolve_all

    pages = [DOCS.parent / "README.md", *sorted(DOCS.glob("*.md"))]
    lists = {
        (page.name, found)
        for page in pages
        for found in re.findall(r"--planners[ =`]+`?([\w.,:=\-/]+)", page.read_text())
    }
    assert len(lists) >= 4, lists
    for page, text in sorted(lists):
        try:
            resolve_all(text.strip("`."))
        except (KeyError, ValueError) as error:  # an unknown planner or parameter
            raise AssertionError(f"{page}: --planners {text}: {error}") from None


def test_models_page_lists_every_learned_model_as_registered():
    from learned.models import MODELS

    inputs = {False: "image + goal", True: "image + goal + (Δrow, Δcol, distance)"}
    expected = [f"| `{m.id}` | `{m.arch}` | {m.label} | {m.description} | {inputs[m.coords]} |" for m in MODELS.values()]
    lines = (DOCS / "models.md").read_text().splitlines()
    header = lines.index("| model id | architecture | in tables and figures | planner | input channels |")
    rows = [line for line in lines[header + 2 : header + 2 + len(expected) + 1] if line.startswith("|")]
    assert rows == expected, "docs/models.md's model table differs from learned.models.MODELS"
