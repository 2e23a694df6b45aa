"""The option reference of docs/cli.md, generated from the click commands themselves.

    python -m compare.cli.reference --write    # refresh docs/cli.md (run from the repository root)

A test regenerates it and compares, so the page cannot drift from the CLI.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import click

BEGIN = "<!-- BEGIN GENERATED REFERENCE (python -m compare.cli.reference --write) -->"
END = "<!-- END GENERATED REFERENCE -->"
PAGE = Path("docs") / "cli.md"


def _commands(command: click.Command, path: list[str]) -> Iterator[tuple[list[str], click.Command]]:
    yield path, command
    if isinstance(command, click.Group):
        for name in sorted(command.commands):
            yield from _commands(command.commands[name], [*path, name])


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _default(option: click.Option) -> str:
    """The default as the page shows it: required, a value, or blank for none."""
    if option.required:
        return "required"
    value = option.default
    unset = value is None or value is getattr(click.core, "UNSET", None) or (option.is_flag and not value)
    return "" if unset else f"`{value}`"


def reference_markdown() -> str:
    """One section per command: its help line, its arguments and every option with its default."""
    from compare.cli.main import cli

    parts = [BEGIN, "", "## Reference", ""]
    for path, command in _commands(cli, ["compare"]):
        if isinstance(command, click.Group) and path != ["compare"]:
            continue
        usage = " ".join([*path, *(p.human_readable_name for p in command.params if isinstance(p, click.Argument))])
        parts += [f"### `{usage}`", "", _cell(command.help or command.short_help or ""), ""]
        options = [p for p in command.params if isinstance(p, click.Option) and not p.hidden]
        if options:
            parts += ["| option | meaning | default |", "|---|---|---|"]
            for option in options:
                names = ", ".join(f"`{name}`" for name in option.opts + option.secondary_opts)
                default = _default(option)
                parts.append(f"| {names} | {_cell(option.help or '')} | {default} |")
            parts.append("")
    parts.append(END)
    return "\n".join(parts) + "\n"


def current_block(page: str) -> str:
    """The generated block as it stands in the page ('' when missing)."""
    if BEGIN not in page or END not in page:
        return ""
    return page[page.index(BEGIN) : page.index(END) + len(END)] + "\n"


def main() -> None:
    if sys.argv[1:] != ["--write"]:
        print(reference_markdown(), end="")
        return
    page = PAGE.read_text()
    block = current_block(page)
    PAGE.write_text(page.replace(block, reference_markdown()) if block else page.rstrip("\n") + "\n\n" + reference_markdown())


if __name__ == "__main__":
    main()
