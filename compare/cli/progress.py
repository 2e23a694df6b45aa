"""Rich progress bars drawn from the library's progress reports (:data:`learned.progress.Progress`).

The library layers only report; the command line decides whether and how
progress is drawn: :class:`ProgressBars` for dataset builds, training and the
reproduction, :func:`task_bar` for ``compare run``'s tasks.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress, TaskID


class ProgressBars:
    """A progress callback that draws one bar per label, from the label's first report until :meth:`close`.

    The display starts at the first report, not before: a dataset build
    reports once its worker processes are forked, so the display's refresh
    thread never exists in a fork.  rich is imported then too, keeping it
    out of the command line's start-up.
    """

    def __init__(self) -> None:
        self._display: Progress | None = None
        self._bars: dict[str, TaskID] = {}

    def __call__(self, label: str, done: int, total: int, note: str) -> None:
        if self._display is None:
            self._display = _display()
            self._display.start()
        if label not in self._bars:
            self._bars[label] = self._display.add_task(label, total=total, note="")
        self._display.update(self._bars[label], completed=done, total=total, note=note)

    def close(self) -> None:
        """Stop drawing; the bars drawn so far stay on screen, and a later report starts a new display."""
        if self._display is not None:
            self._display.stop()
            self._display, self._bars = None, {}


def _display() -> Progress:
    """Label, bar, done/total, time elapsed, then the work's note, or the time remaining for work that reports none."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.table import Column
    from rich.text import Text

    class NoteOrRemaining(ProgressColumn):
        def __init__(self) -> None:
            super().__init__(table_column=Column(no_wrap=True))  # a note is cut at the edge, as rich's TextColumn cuts it
            self.remaining = TimeRemainingColumn()

        def render(self, task):  # rich's Task in, a renderable out
            note = task.fields.get("note", "")
            return Text(note, style="none", justify="left") if note else self.remaining.render(task)

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), NoteOrRemaining())


@contextmanager
def progress_bars(enabled: bool) -> Iterator[ProgressBars | None]:
    """Bars for the library calls inside the block (None when ``enabled`` is false), closed when it ends."""
    if not enabled:
        yield None
        return
    bars = ProgressBars()
    try:
        yield bars
    finally:
        bars.close()


def task_bar(console: Console) -> Progress:
    """Tasks done out of all tasks of the experiment (resumed ones count as done); drawn only on a terminal."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("tasks"),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[note]}"),
        console=console,
        disable=not console.is_terminal,
    )
