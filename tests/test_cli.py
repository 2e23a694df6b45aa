"""The ``compare`` command line: entry points, listing, exit codes."""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time

import pytest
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
    both = CliRunner().invoke(cli, ["list", "--terrain", "--suites"])
    assert both.exit_code == 2 and both.output == "error: give --terrain or --suites, not both\n"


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


def _interrupt(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize(
    ("arguments", "target", "said"),
    [
        (["train", "--model", "dcnn", "--dataset", "d", "--out", "run"], "learned.training.train", "nothing was checkpointed"),
        (["train", "--model", "dcnn", "--dataset", "d", "--out", "."], "learned.training.train", "with --resume to continue"),
        (["reproduce", "paper", "--scale", "tiny", "--out", "rp"], "compare.reproduce.reproduce", "run the same command again"),
        (["dataset", "build", "--preset", "tiny-grid16", "--out", "ds"], "learned.datasets.build_dataset", "no dataset was written"),
        (["list", "--terrain"], "terrain.available_generators", "nothing was left half-written"),
    ],
)
def test_an_interrupted_command_says_what_it_kept_and_exits_130(tmp_path, monkeypatch, arguments, target, said):
    module, name = target.rsplit(".", 1)
    monkeypatch.setattr(importlib.import_module(module), name, _interrupt)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "checkpoint.json").write_text("{}")  # a run in "." has finished an epoch; one in "run" has not
    result = CliRunner().invoke(cli, arguments)
    assert result.exit_code == 130, result.output
    assert result.output.startswith("interrupted: ") and said in result.output and "Aborted" not in result.output


class _InterruptingImport:
    """An import finder that stands for a Ctrl-C arriving while the command line is being imported."""

    def find_spec(self, name, path=None, target=None):
        if name == "compare.cli.main":
            raise KeyboardInterrupt
        return None


def test_an_interruption_while_the_command_line_imports_ends_with_one_line_and_130(monkeypatch, capsys):
    from compare.cli import entry

    monkeypatch.delitem(sys.modules, "compare.cli.main")
    monkeypatch.setattr(sys, "meta_path", [_InterruptingImport(), *sys.meta_path])
    with pytest.raises(SystemExit) as ended:
        entry.main()
    assert ended.value.code == 130
    said = capsys.readouterr()
    assert said.err == "interrupted: before the command began, nothing was written\n" and said.out == ""


def test_the_console_script_and_python_m_compare_start_through_the_guarded_entry():
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    scripts = tomllib.loads((root / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["compare"] == "compare.cli.entry:main"
    assert "from compare.cli.entry import main" in (root / "compare" / "__main__.py").read_text()


def test_sigterm_still_ends_a_child_forked_while_the_command_turns_it_into_an_interruption():
    """A dataset build's pool ends its workers with SIGTERM; a worker must die of it, not raise and carry on."""
    from compare.cli.run import sigterm_interrupts

    with sigterm_interrupts():
        child = os.fork()
        if child == 0:  # the child: wait to be terminated; whatever happens, never return into pytest
            try:
                time.sleep(30)
            finally:
                os._exit(0)
        time.sleep(0.2)
        os.kill(child, signal.SIGTERM)
        _, status = os.waitpid(child, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGTERM
