"""Named arrays on disk: one ``.npy`` file each plus ``manifest.json``, opened lazily, checked always.

Layout of a store directory::

    manifest.json      what the arrays are, how they were made, their checksums
    <name>.npy         one array per file, NumPy's self-describing format

Arrays are memory-mapped, never unpickled (``allow_pickle=False``; object
dtypes are refused).  Integrity is checked in three tiers so that opening a
large store reads no array in full, yet no damaged byte is used silently:

1. on open: every file exists, its ``.npy`` header matches the manifest's
   dtype and shape, and its size is exactly header + data (truncation or
   padding is caught here);
2. on read through :meth:`ArrayStore.rows`: the fixed-size blocks the rows
   fall in are hashed (sha256) against the manifest the first time they are
   touched -- a flipped byte is caught before it is returned;
3. on demand, :meth:`ArrayStore.verify` hashes every file whole against its
   sha256 in the manifest.

:meth:`ArrayStore.raw` hands out the bare memory map for bulk access; it is
covered by tiers 1 and 3 only.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

MANIFEST = "manifest.json"
#: Bytes per checksum block (tier 2).
BLOCK_BYTES = 1 << 20
_READ_CHUNK = 1 << 22


class DatasetError(ValueError):
    """A store that cannot be created or opened as asked (missing, incomplete, wrong kind)."""


class DatasetCorruptError(DatasetError):
    """A store whose files do not match their manifest: truncated, tampered or damaged."""


def _header(path: Path) -> tuple[tuple[int, ...], np.dtype, bool, int]:
    """(shape, dtype, fortran_order, data offset) from a ``.npy`` header, reading nothing else."""
    try:
        with path.open("rb") as handle:
            version = np.lib.format.read_magic(handle)
            reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, fortran, dtype = reader(handle, max_header_size=1 << 16)
            return tuple(shape), dtype, fortran, handle.tell()
    except (ValueError, OSError, SyntaxError) as error:
        raise DatasetCorruptError(f"{path}: unreadable .npy header ({error})") from None


def _hash_file(path: Path, offset: int, block_bytes: int) -> tuple[str, list[str]]:
    """sha256 of the whole file and of each ``block_bytes`` block of the data after ``offset``."""
    whole = hashlib.sha256()
    blocks: list[str] = []
    with path.open("rb") as handle:
        head = handle.read(offset)
        whole.update(head)
        while True:
            chunk = handle.read(block_bytes)
            if not chunk:
                break
            whole.update(chunk)
            blocks.append(hashlib.sha256(chunk).hexdigest())
    return whole.hexdigest(), blocks


def allocate(directory: str | Path, arrays: dict[str, tuple[tuple[int, ...], Any]]) -> dict[str, np.memmap]:
    """Create ``<name>.npy`` files of the given (shape, dtype), zero-filled, open for writing.

    ``directory`` must not exist yet or be empty, so a build never mixes with
    an older one.
    """
    directory = Path(directory)
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise DatasetError(f"{directory}: already exists and is not an empty directory; choose a new output directory")
    directory.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, (shape, dtype) in arrays.items():
        if np.dtype(dtype).hasobject:
            raise DatasetError(f"array {name!r}: object dtypes cannot be stored without pickle")
        out[name] = np.lib.format.open_memmap(directory / f"{name}.npy", mode="w+", dtype=dtype, shape=shape)
    return out


def finalize(directory: str | Path, names: Iterable[str], manifest: dict) -> dict:
    """Checksum the written arrays and write ``manifest.json`` (last, atomically): the store is complete."""
    directory = Path(directory)
    entries = {}
    for name in names:
        path = directory / f"{name}.npy"
        shape, dtype, fortran, offset = _header(path)
        whole, blocks = _hash_file(path, offset, BLOCK_BYTES)
        entries[name] = {
            "file": path.name,
            "dtype": dtype.str,
            "shape": list(shape),
            "header_bytes": offset,
            "data_bytes": int(np.prod(shape, dtype=np.int64)) * dtype.itemsize,
            "sha256": whole,
            "block_bytes": BLOCK_BYTES,
            "block_sha256": blocks,
        }
    manifest = {**manifest, "arrays": entries}
    temporary = directory / f".{MANIFEST}.tmp"
    temporary.write_text(json.dumps(manifest, indent=1, sort_keys=False) + "\n")
    os.replace(temporary, directory / MANIFEST)
    return manifest


class ArrayStore:
    """A store opened read-only: headers and sizes checked, data mapped, blocks verified on first use."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        path = self.directory / MANIFEST
        if not self.directory.is_dir():
            raise DatasetError(f"{self.directory}: no such dataset directory")
        if not path.is_file():
            raise DatasetError(f"{self.directory}: no {MANIFEST} (not a dataset, or its build did not finish)")
        try:
            self.manifest = json.loads(path.read_text())
            entries = self.manifest["arrays"]
        except (ValueError, KeyError, TypeError) as error:
            raise DatasetCorruptError(f"{path}: not a valid manifest ({error})") from None
        self._entries: dict[str, dict] = {}
        self._maps: dict[str, tuple[np.memmap, np.ndarray]] = {}
        self._verified: dict[str, set[int]] = {}
        for name, entry in entries.items():
            self._open(name, entry)

    def _open(self, name: str, entry: dict) -> None:
        try:
            path = self.directory / entry["file"]
            shape, dtype = tuple(entry["shape"]), np.dtype(entry["dtype"])
            offset, data_bytes = int(entry["header_bytes"]), int(entry["data_bytes"])
        except (KeyError, TypeError, ValueError) as error:
            raise DatasetCorruptError(f"{self.directory / MANIFEST}: bad entry for array {name!r} ({error})") from None
        if Path(entry["file"]).name != entry["file"]:
            raise DatasetCorruptError(
                f"{self.directory / MANIFEST}: array {name!r} points outside the dataset ({entry['file']!r})"
            )
        if not path.is_file():
            raise DatasetCorruptError(f"{path}: missing (listed in the manifest)")
        found_shape, found_dtype, fortran, found_offset = _header(path)
        if (found_shape, found_dtype, fortran, found_offset) != (shape, dtype, False, offset):
            raise DatasetCorruptError(
                f"{path}: header says {found_dtype.str} {list(found_shape)} but the manifest says {dtype.str} {list(shape)}"
            )
        size = path.stat().st_size
        if size != offset + data_bytes:
            what = "truncated" if size < offset + data_bytes else "longer than its data"
            raise DatasetCorruptError(f"{path}: {what} ({size} bytes, expected {offset + data_bytes})")
        raw = np.memmap(path, dtype=np.uint8, mode="r")
        typed = np.frombuffer(raw, dtype=dtype, count=int(np.prod(shape, dtype=np.int64)), offset=offset).reshape(shape)
        self._entries[name] = entry
        self._maps[name] = (raw, typed)
        self._verified[name] = set()

    @property
    def names(self) -> list[str]:
        return list(self._entries)

    def entry(self, name: str) -> dict:
        if name not in self._entries:
            raise DatasetError(f"{self.directory}: no array {name!r}; it has {', '.join(self._entries)}")
        return self._entries[name]

    def raw(self, name: str) -> np.ndarray:
        """The read-only memory map of an array (size/header checked; blocks not verified)."""
        self.entry(name)
        return self._maps[name][1]

    def rows(self, name: str, start: int, stop: int | None = None) -> np.ndarray:
        """A copy of rows ``start:stop`` of an array's first axis, after verifying the blocks they lie in."""
        entry = self.entry(name)
        raw, typed = self._maps[name]
        stop = start + 1 if stop is None else stop
        if not 0 <= start < stop <= typed.shape[0]:
            raise IndexError(f"rows {start}:{stop} outside array {name!r} of {typed.shape[0]} rows")
        row_bytes = typed[0].nbytes if typed.ndim > 1 else typed.itemsize
        block = int(entry["block_bytes"])
        first, last = start * row_bytes // block, (stop * row_bytes - 1) // block
        for index in range(first, last + 1 if row_bytes else first):
            if index not in self._verified[name]:
                self._check_block(name, index)
        return np.array(typed[start:stop])

    def _check_block(self, name: str, index: int) -> None:
        entry = self._entries[name]
        raw, _ = self._maps[name]
        begin = int(entry["header_bytes"]) + index * int(entry["block_bytes"])
        end = min(begin + int(entry["block_bytes"]), int(entry["header_bytes"]) + int(entry["data_bytes"]))
        expected = entry["block_sha256"]
        if index >= len(expected) or hashlib.sha256(raw[begin:end]).hexdigest() != expected[index]:
            raise DatasetCorruptError(
                f"{self.directory / entry['file']}: bytes {begin}..{end} do not match their checksum (file damaged or tampered)"
            )
        self._verified[name].add(index)

    def verify(self, names: Iterable[str] | None = None) -> None:
        """Hash every file whole against the manifest; raises DatasetCorruptError naming the first bad file."""
        for name in self.names if names is None else names:
            entry = self.entry(name)
            path = self.directory / entry["file"]
            whole, blocks = _hash_file(path, int(entry["header_bytes"]), int(entry["block_bytes"]))
            if whole != entry["sha256"] or blocks != entry["block_sha256"]:
                raise DatasetCorruptError(
                    f"{path}: sha256 {whole[:12]}... does not match the manifest's {entry['sha256'][:12]}..."
                )
            self._verified[name].update(range(len(blocks)))
