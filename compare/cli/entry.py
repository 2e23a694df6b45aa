"""The console script's entry point, kept apart from the command line it starts.

Importing the command line takes a second or two (numba, numpy, the
registries); a Ctrl-C in that time would otherwise end with Python's
traceback instead of the one line every command ends an interruption with.
"""

from __future__ import annotations

import sys

#: The exit code of every command a Ctrl-C or SIGTERM ended (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130


def main(prog_name: str | None = None) -> None:
    """Import the command line, then run it; an interruption during the import exits 130 with one line."""
    try:
        from compare.cli.main import main as run_command_line
    except KeyboardInterrupt:
        sys.stderr.write("interrupted: before the command began, nothing was written\n")
        raise SystemExit(INTERRUPTED) from None
    run_command_line(prog_name)
