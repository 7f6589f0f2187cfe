"""Plain data and files that are never half-written: atomic writes (a temporary file renamed when
complete), CSV tables with exact, shortest round trips, numpy values as YAML/JSON-ready Python data."""

from __future__ import annotations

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


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (ending in ``suffix``); it is renamed onto ``path`` only if
    the block succeeds, and removed otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    os.chmod(name, 0o666 & ~umask())  # mkstemp makes the file private; give it ordinary permissions
    tmp = Path(name)
    try:
        yield tmp
        os.replace(tmp, path)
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
