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

import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from . import atomic

MANIFEST = "manifest.json"
#: Written first into a build's scratch directory and locked while the build runs (a POSIX lock: forked
#: workers do not inherit it, so it dies with the build's own process).  Only a directory that carries it,
#: unlocked, with nothing but the build's own files, is ever deleted.
BUILD_MARKER = ".roverbench-build"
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


def claim_scratch(directory: str | Path, names: Iterable[str]) -> int:
    """Create a build's scratch ``directory`` with its marker, locked; returns the lock's descriptor (close it when done).

    A scratch directory left by a killed build (marker present and unlocked,
    nothing in it but the build's own files) is removed first.  Anything else
    -- a directory without the marker, foreign files, a build still running --
    is refused, never deleted.
    """
    directory = Path(directory)
    if directory.exists() or directory.is_symlink():
        _remove_stale_scratch(directory, names)
    try:
        directory.mkdir(parents=True)
        fd = os.open(directory / BUILD_MARKER, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as error:
        raise DatasetError(f"{directory}: cannot create the build directory ({error.strerror})") from None
    fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def _remove_stale_scratch(directory: Path, names: Iterable[str]) -> None:
    ours = {BUILD_MARKER, MANIFEST, f".{MANIFEST}.tmp", *(f"{name}.npy" for name in names)}
    if directory.is_symlink() or not directory.is_dir() or not (directory / BUILD_MARKER).is_file():
        raise DatasetError(f"{directory} exists and was not made by a dataset build; move or delete it yourself")
    foreign = sorted(entry.name for entry in directory.iterdir() if entry.name not in ours or not entry.is_file())
    if foreign:
        raise DatasetError(
            f"{directory} holds files a dataset build did not write ({', '.join(foreign[:3])}); move or delete it yourself"
        )
    fd = os.open(directory / BUILD_MARKER, os.O_RDWR | os.O_CLOEXEC)
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except (BlockingIOError, PermissionError):  # EAGAIN or EACCES: another process holds it
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        raise DatasetError(f"{directory} is being written by another dataset build (pid {holder})") from None
    finally:
        os.close(fd)
    shutil.rmtree(directory)


def allocate(directory: str | Path, arrays: dict[str, tuple[tuple[int, ...], Any]]) -> dict[str, np.memmap]:
    """Create ``<name>.npy`` files of the given (shape, dtype), zero-filled, open for writing.

    ``directory`` must not exist yet, be empty or hold only its build marker,
    so a build never mixes with an older one.
    """
    directory = Path(directory)
    if directory.exists() and (not directory.is_dir() or {e.name for e in directory.iterdir()} - {BUILD_MARKER}):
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
    atomic.write_json(directory / MANIFEST, manifest)
    return manifest


#: The JSON type of each field of an array's manifest entry.
_ENTRY_FIELDS = {"file": str, "dtype": str, "shape": list, "header_bytes": int, "data_bytes": int, "sha256": str,
                 "block_bytes": int, "block_sha256": list}  # fmt: skip


def _entry_problem(entry: object) -> str | None:
    """What is wrong with an array's manifest entry (types, dtype, sizes), or None: the checks before any file is read."""
    if not isinstance(entry, dict):
        return f"entry must be an object; got {entry!r:.60}"
    for field, kind in _ENTRY_FIELDS.items():
        value = entry.get(field)
        if not isinstance(value, kind) or isinstance(value, bool):
            return f"field {field!r} must be a JSON {kind.__name__}; got {value!r:.60}"
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in entry["shape"]):
        return f"field 'shape' must list non-negative integers; got {entry['shape']!r:.60}"
    if entry["block_bytes"] < 1 or not all(isinstance(h, str) for h in entry["block_sha256"]):
        return "fields 'block_bytes' / 'block_sha256' must be a positive size and a list of hashes"
    try:
        dtype = np.dtype(entry["dtype"])
    except TypeError:
        return f"field 'dtype' is not a NumPy dtype: {entry['dtype']!r:.60}"
    if dtype.hasobject:
        return f"dtype {dtype} holds Python objects, which are never unpickled"
    if entry["data_bytes"] != int(np.prod(entry["shape"], dtype=np.int64)) * dtype.itemsize:
        return f"field 'data_bytes' ({entry['data_bytes']}) is not the size of a {dtype.str} {entry['shape']} array"
    return None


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
        if not isinstance(entries, dict):
            raise DatasetCorruptError(f"{path}: field 'arrays' must map array names to entries; got {entries!r:.60}")
        self._entries: dict[str, dict] = {}
        self._maps: dict[str, tuple[np.memmap, np.ndarray]] = {}
        self._verified: dict[str, set[int]] = {}
        for name, entry in entries.items():
            self._open(name, entry)

    def _open(self, name: str, entry: dict) -> None:
        problem = _entry_problem(entry)
        if problem:
            raise DatasetCorruptError(f"{self.directory / MANIFEST}: array {name!r}: {problem}")
        path = self.directory / entry["file"]
        shape, dtype = tuple(entry["shape"]), np.dtype(entry["dtype"])
        offset, data_bytes = entry["header_bytes"], entry["data_bytes"]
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
        typed = self.raw(name)
        stop = start + 1 if stop is None else stop
        if not 0 <= start < stop <= typed.shape[0]:
            raise IndexError(f"rows {start}:{stop} outside array {name!r} of {typed.shape[0]} rows")
        self._verify_rows(name, start, stop)
        return np.array(typed[start:stop])

    def take(self, name: str, indices: np.ndarray) -> np.ndarray:
        """A copy of the rows ``indices`` (increasing) of an array's first axis, reading and verifying only their blocks."""
        typed = self.raw(name)
        indices = np.asarray(indices)
        if indices.ndim != 1 or not (np.issubdtype(indices.dtype, np.integer) or indices.size == 0):
            raise IndexError(f"rows of array {name!r} are taken by a 1-D array of integers; got {indices.dtype} of shape {indices.shape}")
        indices = indices.astype(np.int64)
        if len(indices) and not (0 <= indices[0] and indices[-1] < typed.shape[0] and (np.diff(indices) > 0).all()):
            raise IndexError(f"rows of array {name!r} ({typed.shape[0]} rows) must be increasing indices inside it")
        breaks = np.flatnonzero(np.diff(indices) != 1) + 1
        for run in np.split(indices, breaks) if len(indices) else []:
            self._verify_rows(name, int(run[0]), int(run[-1]) + 1)
        return typed[indices]

    def _verify_rows(self, name: str, start: int, stop: int) -> None:
        """Check, once per block, the blocks that rows ``start:stop`` of an array lie in."""
        entry = self._entries[name]
        typed = self._maps[name][1]
        row_bytes = typed[0].nbytes if typed.ndim > 1 else typed.itemsize
        block = int(entry["block_bytes"])
        first, last = start * row_bytes // block, (stop * row_bytes - 1) // block
        for index in range(first, last + 1 if row_bytes else first):
            if index not in self._verified[name]:
                self._check_block(name, index)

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
