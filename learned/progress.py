"""How long library work (a dataset build, a training run) reports its progress: a callback.

The library only reports; the command line draws the bars
(:mod:`compare.cli.progress`), so that code called from a notebook or another
program prints nothing it was not asked to.
"""

from __future__ import annotations

from collections.abc import Callable

#: ``progress(label, done, total, note)``: ``done`` of ``total`` steps of the work named ``label`` are finished, and
#: ``note`` says what happens now ("" when there is nothing to add).  Called in the main process only.
Progress = Callable[[str, int, int, str], None]
