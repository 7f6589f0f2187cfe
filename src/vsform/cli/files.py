"""Where the commands put their files: never half-written, never over a file without ``--force``, and never
deleting a file the command did not write.

* A command that writes a directory (``run``, ``launch``, ``paper``) builds it under a temporary name beside
  the target and renames it into place when complete (:func:`atomic_directory`). A non-empty target is
  refused unless ``--force``; with ``--force`` the command's own files are replaced, and every other file
  there (an ``animation.gif`` made by ``vsform animate``, a user's notes) is carried over into the new
  directory, untouched (hard links, or copies where the file system has none), and named on the console.
* A command that writes files into an existing directory (``plot``, ``animate``, ``report``) refuses to
  replace an existing file unless ``--force`` (:func:`refuse_existing`, :func:`install_files`).

On an error or Ctrl-C nothing half-written is left behind, and an existing target is as it was.
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import os
import re
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsform.errors import ScenarioError
from vsform.io import umask


def os_error_text(exc: OSError) -> str:
    """'cannot write PATH: REASON', naming the path the user gave rather than our temporary one
    (``.NAME.xxxx.partial`` beside it, made by :func:`atomic_directory`)."""
    if exc.filename is None:
        return str(exc)
    name = Path(str(exc.filename))
    m = re.fullmatch(r"\.(.+)\.[^.]+\.partial", name.name)
    shown = name.with_name(m.group(1)) if m else name
    what = {errno.EEXIST: "a file is in the way", errno.ENOTDIR: "a part of the path is a file, not a directory",
            errno.EACCES: "permission denied", errno.EROFS: "read-only file system",
            errno.ENOENT: "no such directory"}.get(exc.errno or 0, exc.strerror or str(exc))
    return f"cannot write {shown}: {what}"


def check_target(path: Path, force: bool) -> None:
    """Refuse an output directory that is a file, or that is not empty (unless ``force``)."""
    if path.exists() and not path.is_dir():
        raise ScenarioError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise ScenarioError(f"--out {path}: exists and is not empty; use --force to replace the files this "
                            "command writes (other files there are kept)")


def refuse_existing(paths: Iterable[Path], force: bool) -> None:
    """Refuse to replace existing files unless ``force`` (the message names them and the way out)."""
    present = [p for p in paths if p.exists()]
    if present and not force:
        more = f" (and {len(present) - 1} more)" if len(present) > 1 else ""
        raise ScenarioError(f"{present[0]}{more}: exists; use --force to replace "
                            f"{'it' if len(present) == 1 else 'them'}, or --out to write elsewhere")
    for p in present:
        if p.is_dir():
            raise ScenarioError(f"{p}: is a directory; give --out a file name")


@contextlib.contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold Ctrl-C during a few renames, so that DIR is either the old or the new one, never missing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Treat SIGTERM like Ctrl-C, so that the clean-up of a partial output runs for both."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def open_permissions(root: Path) -> None:
    """Give a finished temporary tree the permissions of ordinary new files (mkdtemp/mkstemp make them private)."""
    mask = umask()
    os.chmod(root, 0o777 & ~mask)
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            os.chmod(os.path.join(dirpath, d), 0o777 & ~mask)
        for f in filenames:
            path = os.path.join(dirpath, f)
            if not os.path.islink(path):
                os.chmod(path, 0o666 & ~mask)


def _tree(root: Path) -> tuple[set[str], set[str]]:
    """(files, directories) below ``root``, as relative POSIX paths; symbolic links count as files and are
    not followed."""
    files: set[str] = set()
    dirs: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(root):
        rel = Path(dirpath).relative_to(root)
        for d in list(dirnames):
            if os.path.islink(os.path.join(dirpath, d)):
                files.add((rel / d).as_posix())
                dirnames.remove(d)
            else:
                dirs.add((rel / d).as_posix())
        files.update((rel / f).as_posix() for f in filenames)
    return files, dirs


def _carry(src: Path, dst: Path) -> None:
    """Put ``src`` at ``dst`` without touching ``src``: a hard link, else a copy (metadata kept)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:
        shutil.copy2(src, dst, follow_symlinks=False)


@dataclass
class Replacement:
    """What :func:`atomic_directory` did to an existing directory (filled in when the block succeeds)."""

    kept: list[str] = field(default_factory=list)
    """Files that were there, not written by this command, carried over (relative paths)."""


@contextlib.contextmanager
def atomic_directory(path: Path, force: bool = False, owns: Iterable[str] = (),
                     replacement: Replacement | None = None) -> Iterator[Path]:
    """A temporary directory beside ``path``, renamed onto it when the block succeeds.

    An existing non-empty ``path`` is refused unless ``force``. With ``force`` the new directory replaces
    it, after the new one is complete; the files of the old one that this command did not write now --
    and that do not match ``owns`` (glob patterns, relative paths, of files the command writes only
    sometimes, such as ``report.html``) -- are carried over into the new one first, so that a re-run never
    deletes a file it did not write (their relative paths end in ``replacement.kept``). On any error or
    interruption the temporary directory is removed: nothing half-written is left, and an existing
    ``path`` is untouched.
    """
    path = Path(path)
    patterns = tuple(owns)
    check_target(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent))
    try:
        yield tmp
        open_permissions(tmp)
        kept: list[str] = []
        if path.is_dir() and any(path.iterdir()):
            check_target(path, force)
            new_files, new_dirs = _tree(tmp)
            old_files, old_dirs = _tree(path)
            for rel in sorted(old_files - new_files):
                if any(fnmatch.fnmatchcase(rel, p) for p in patterns):
                    continue  # this command's own output of an earlier run, not written this time: stale
                parents = {Path(rel).parents[k].as_posix() for k in range(len(Path(rel).parents) - 1)}
                if rel in new_dirs or parents & new_files:
                    raise ScenarioError(f"{path / rel}: is in the way of this command's output; move it, or "
                                        "write elsewhere with --out")
                _carry(path / rel, tmp / rel)
                kept.append(rel)
            for rel in sorted(old_dirs - new_dirs):  # a user's empty directories, too
                if not (tmp / rel).exists() and not any((path / rel).iterdir()):
                    (tmp / rel).mkdir(parents=True, exist_ok=True)
        with deferred_interrupt():
            check_target(path, force)
            if path.is_dir() and not any(path.iterdir()):
                path.rmdir()
            if path.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
                old.rmdir()
                os.replace(path, old)
                os.replace(tmp, path)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, path)
        if replacement is not None:
            replacement.kept = kept
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def staged_files(directory: Path, force: bool) -> Iterator[Path]:
    """A temporary directory beside ``directory`` whose files, when the block succeeds, are moved into
    ``directory`` (created if need be) -- refused, before any is moved, if one of them exists there and not
    ``force``. Other files in ``directory`` are left alone; nothing half-written is left on an error."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ScenarioError(f"{directory}: exists and is not a directory")
    directory.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".partial", dir=directory.parent))
    try:
        yield tmp
        open_permissions(tmp)
        files, _ = _tree(tmp)
        refuse_existing([directory / rel for rel in sorted(files)], force)
        directory.mkdir(parents=True, exist_ok=True)
        with deferred_interrupt():
            for rel in sorted(files):
                (directory / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp / rel, directory / rel)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
