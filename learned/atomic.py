"""Files written whole or not at all: a killed process leaves the old file or the new one, never half of one.

Each writer puts the bytes in a hidden temporary file beside the target,
flushes them to disk and renames it over the target (``os.replace`` is atomic
on one file system). A pair of files that must agree (tensors and the JSON
that hashes them) needs more than this: see :mod:`learned.checkpoint`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def scratch_name(path: Path) -> Path:
    """The temporary name beside ``path`` that a write goes to first; it keeps the suffix, which some writers read."""
    return path.with_name(f".{path.stem}.tmp{path.suffix}")


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """Yield a scratch path for a writer that wants a file name (``savefig``, ``csv``); rename it over ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scratch = scratch_name(path)
    try:
        yield scratch
        with scratch.open("rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(scratch, path)
    except BaseException:
        scratch.unlink(missing_ok=True)
        raise


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with replacing(path) as scratch:
        scratch.write_bytes(data)


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode())


def write_json(path: str | Path, data: object) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    write_text(path, json.dumps(data, indent=1) + "\n")
