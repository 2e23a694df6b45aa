"""What every test of a user error on the command line asserts: exit code 2, one ``error:`` line, no traceback."""

from __future__ import annotations

from click.testing import CliRunner

from compare.cli.main import cli


def fails_with_one_line(args: list[str], *expected: str) -> str:
    """Run ``compare ARGS`` in-process; assert the one-line failure and that it names each of ``expected``."""
    result = CliRunner().invoke(cli, args)
    output = result.output.strip()
    assert result.exit_code == 2, output
    assert "Traceback" not in output and len(output.splitlines()) == 1, output
    assert output.startswith("error: "), output
    for text in expected:
        assert text in output, output
    return output
