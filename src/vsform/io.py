"""Plain data and files that are never half-written: atomic writes (a temporary file renamed when
complete), CSV tables with exact round trips, numpy values as YAML/JSON-ready Python data."""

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


def write_table(path: Path, columns: list[str], rows: np.ndarray, int_columns: set[int] | None = None) -> None:
    """Write a CSV table atomically; float columns with 17 significant digits (exact round trip)."""
    int_columns = int_columns or set()
    fmt = ",".join("%d" if k in int_columns else "%.17g" for k in range(len(columns)))
    with atomic_path(path) as tmp:
        np.savetxt(tmp, rows, delimiter=",", header=",".join(columns), comments="", fmt=fmt)
