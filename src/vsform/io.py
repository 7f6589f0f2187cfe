"""Plain data and files that are never half-written: atomic writes (a temporary file, flushed to the disk,
renamed when complete), CSV tables with exact, shortest round trips, numpy values as YAML/JSON-ready
Python data."""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


def plain_data(obj: Any) -> Any:
    """``obj`` with numpy scalars and arrays turned into Python numbers and lists (YAML/JSON-ready)."""
    if isinstance(obj, Mapping):
        return {str(k): plain_data(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [plain_data(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def umask() -> int:
    """The process's current umask (read without changing it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_file(path: str | Path) -> None:
    """Flush a file's data to the disk (``fsync``), so that a rename after it never exposes a file whose
    blocks a power cut would lose."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_directory(path: str | Path) -> None:
    """Flush a directory's entries to the disk (``fsync`` of the directory), so that a rename into it
    survives a power cut. Where directories cannot be synced (Windows; some file systems say EINVAL) this
    does nothing: the rename is still atomic, only not yet durable."""
    if os.name == "nt":
        return
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF, errno.EACCES):
            raise
    finally:
        os.close(fd)


def fsync_tree(root: str | Path) -> None:
    """:func:`fsync_file` every regular file below ``root`` and :func:`fsync_directory` every directory
    (deepest first), without following symbolic links. A file that cannot be opened (a user's unreadable
    file carried into the tree) is skipped: it is not this command's data."""
    for dirpath, _, filenames in os.walk(root, topdown=False):
        for f in filenames:
            path = os.path.join(dirpath, f)
            if not os.path.islink(path):
                try:
                    fsync_file(path)
                except PermissionError:
                    continue
        fsync_directory(dirpath)


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (ending in ``suffix``); if the block succeeds it is flushed to
    the disk (``fsync``), renamed onto ``path``, and the directory flushed too, so that ``path`` is either
    the old file or the whole new one, even after a crash or a power cut; otherwise it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    os.chmod(name, 0o666 & ~umask())  # mkstemp makes the file private; give it ordinary permissions
    tmp = Path(name)
    try:
        yield tmp
        if tmp.is_file():
            fsync_file(tmp)
        os.replace(tmp, path)
        fsync_directory(path.parent)
    finally:
        tmp.unlink(missing_ok=True)


def float_text(x: float) -> str:
    """The shortest decimal that reads back as exactly ``x`` (Python's ``repr``: ``0.1``, not
    ``0.10000000000000001``; ``nan``, ``inf`` and ``-inf`` as such)."""
    return repr(float(x))


def write_table(path: Path, columns: list[str], rows: np.ndarray, int_columns: set[int] | None = None) -> None:
    """Write a CSV table atomically: a header line, then one line per row.

    Float columns are written as their shortest round-trip decimal (:func:`float_text`): exact (reading
    the file gives back the same float64, bit for bit) and as short as that allows, so a time on a 0.1 s
    grid reads ``0.1``, and a number that is not a short decimal keeps all the digits it needs (up to 17
    significant). Columns in ``int_columns`` are whole numbers.
    """
    ints = sorted(int_columns or ())
    n = len(columns)
    rows = np.asarray(rows, dtype=float).reshape(-1, n)
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(columns) + "\n")
        block = 65536  # rows formatted at a time: memory bounded for long runs
        for start in range(0, rows.shape[0], block):
            lines = []
            for row in rows[start:start + block].tolist():  # Python floats: repr is the shortest round trip
                for k in ints:
                    row[k] = int(row[k])
                lines.append(",".join(map(repr, row)))
            f.write("\n".join(lines) + "\n")
