"""The ``compare`` command line: entry points, listing, exit codes."""

from __future__ import annotations

import subprocess
import sys

from click.testing import CliRunner

from compare.cli.main import cli


def test_list_shows_planners_with_tags():
    result = CliRunner().invoke(cli, ["list"])
    assert result.exit_code == 0, result.output
    for name in ("astar", "dijkstra"):
        assert name in result.output
    assert "optimal" in result.output


def test_list_terrain_shows_generators():
    result = CliRunner().invoke(cli, ["list", "--terrain"])
    assert result.exit_code == 0 and "grid-random-v1" in result.output


def test_version_and_help():
    runner = CliRunner()
    assert runner.invoke(cli, ["--version"]).output.startswith("roverbench, version ")
    assert "list" in runner.invoke(cli, ["--help"]).output


def test_unknown_command_exits_2_without_traceback():
    result = CliRunner().invoke(cli, ["lsit"])
    assert result.exit_code == 2
    assert "Traceback" not in result.output


def test_python_dash_m_compare_is_the_same_entry():
    done = subprocess.run([sys.executable, "-m", "compare", "list"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "astar" in done.stdout
