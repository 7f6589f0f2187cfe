"""Where the commands put their files: never half-written, never over a file without ``--force``, never
deleting a file the command did not write, and never two writers at once.

* A command that writes a directory (``run``, ``launch``, ``paper``) builds it under a temporary name beside
  the target and renames it into place when complete (:func:`atomic_directory`). A non-empty target is
  refused unless ``--force``; with ``--force`` the command's own files are replaced, and every other file
  there (an ``animation.gif`` made by ``vsform animate``, a user's notes) is carried over into the new
  directory, untouched (hard links, or copies where the file system has none), and named on the console.
  The old directory is swapped for the new one in one step (``renameat2(RENAME_EXCHANGE)`` on Linux), so
  that the target is never absent; elsewhere the old one is renamed aside, the new one in, and the old one
  removed, and an interruption between the two renames is undone by the next run (:func:`clean_stale`).
* A command that writes files into an existing directory (``plot``, ``animate``, ``report``) refuses to
  replace an existing file unless ``--force`` (:func:`refuse_existing`, :func:`install_files`).
* Temporary directories are ``.NAME.RANDOM.partial`` beside their target, each with an owner file
  ``.NAME.RANDOM.owner`` (the process id, host, boot and start time of the process writing it), made
  before it and removed after it. A process killed outright (SIGKILL, a power cut) cannot remove them;
  the next command that writes into the same parent directory removes those whose owner is dead, and says
  how much it freed (:func:`clean_stale`). One whose owner is alive, on another host, or unknown is
  never touched.
* While a command writes a target it holds the lock ``.NAME.lock`` beside it (``flock``; its holder's pid
  in it), so that a second command writing the same target is refused at its start
  (:class:`~vsform.errors.OutputBusyError`), not after its whole run. The kernel releases the lock of a
  process that dies, so a stale lock is simply taken over.

On an error or Ctrl-C nothing half-written is left behind, and an existing target is as it was.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fnmatch
import json
import os
import re
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsform.errors import OutputBusyError, ScenarioError
from vsform.io import fsync_directory, fsync_tree, umask

if os.name == "posix":
    import fcntl
else:  # pragma: no cover - Windows: the lock is an O_EXCL file with its owner's pid
    fcntl = None  # type: ignore[assignment]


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
    """Hold Ctrl-C and SIGTERM during a few renames, so that DIR is either the old or the new one, never
    missing; a signal that came meanwhile is delivered again afterwards (to the handler it had before)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    for signum in dict.fromkeys(caught):
        signal.raise_signal(signum)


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


# ---------------------------------------------------------------------------------------------------
# Owners, locks, stale temporary directories
# ---------------------------------------------------------------------------------------------------

OWNER_SUFFIX = ".owner"
PARTIAL_SUFFIX = ".partial"
ASIDE_SUFFIX = ".old"
LOCK_SUFFIX = ".lock"
UNREADABLE_OWNER_AGE_S = 60.0
"""An owner file still empty this long after it was made belongs to a process killed while making it (it
is written within microseconds)."""


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip() or None
    except OSError:
        return None


def _start_time(pid: int) -> str | None:
    """The start time of a process (clock ticks since boot, Linux's /proc), which tells a process from a later
    one that reuses its pid; None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rfind(")") + 2:].split()
    return fields[19] if len(fields) > 19 else None


def _zombie(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2:][:1] == "Z"


def owner_record(target: Path) -> dict[str, Any]:
    """What an owner or lock file says of this process: pid, host, boot id and start time, the target, the
    command line and the time it began."""
    pid = os.getpid()
    return {"pid": pid, "host": socket.gethostname(), "boot_id": _boot_id(), "start": _start_time(pid),
            "target": target.name, "since": time.strftime("%Y-%m-%d %H:%M:%S"), "command": " ".join(sys.argv)}


def owner_alive(owner: dict[str, Any]) -> bool | None:
    """Whether the process an owner record names still runs: True, False, or None where this host cannot
    tell (another host)."""
    if owner.get("host") != socket.gethostname():
        return None
    boot = _boot_id()
    if owner.get("boot_id") and boot and owner["boot_id"] != boot:
        return False  # made before the machine restarted
    pid = owner.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, another user's
    except OSError:
        return None
    if _zombie(pid):
        return False
    start = _start_time(pid)
    return not (owner.get("start") and start and owner["start"] != start)  # a later process with its pid


def _read_owner(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _holder_text(owner: dict[str, Any] | None) -> str:
    if not owner:
        return "another process"
    return (f"another vsform process (pid {owner.get('pid')} on {owner.get('host')}, since {owner.get('since')}"
            + (f": {owner['command']}" if owner.get("command") else "") + ")")


@contextlib.contextmanager
def output_lock(path: Path, label: str = "--out ") -> Iterator[None]:
    """Hold the lock of the target ``path`` (the file ``.NAME.lock`` beside it) for the block.

    Raises :class:`~vsform.errors.OutputBusyError` at once if another process holds it. The lock is
    ``flock`` (the kernel drops it when its holder dies, even by SIGKILL, so a stale lock file is taken
    over); where the file system has no ``flock``, the file is made with O_EXCL and holds its owner's pid,
    and one whose owner is dead is taken over. The file is removed when the block ends.
    """
    lock = path.parent / f".{path.name}{LOCK_SUFFIX}"
    fd = _acquire(lock, path, label)
    try:
        yield
    finally:
        _release(lock, fd)


def _acquire(lock: Path, target: Path, label: str) -> int:
    record = (json.dumps(owner_record(target)) + "\n").encode("utf-8")
    mode = 0o666 & ~umask()
    for _ in range(1000):
        try:
            fd, created = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, mode), True
        except FileExistsError:
            try:
                fd, created = os.open(lock, os.O_RDWR), False
            except FileNotFoundError:
                continue  # removed by its holder meanwhile
        try:
            if fcntl is None:
                raise OSError(errno.ENOLCK, "no flock")
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputBusyError(f"{label}{target}: {_holder_text(_read_owner(lock))} is writing it; wait for "
                                  "it to end, or write elsewhere with --out") from None
        except OSError as exc:
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL):
                os.close(fd)
                raise
            if created:  # no flock here: the file made with O_EXCL is the lock
                os.write(fd, record)
                return fd
            os.close(fd)
            owner = _read_owner(lock)
            if owner is not None and owner_alive(owner) is False:
                lock.unlink(missing_ok=True)  # a dead holder's: taken over
                continue
            raise OutputBusyError(f"{label}{target}: {_holder_text(owner)} is writing it (its lock {lock}); "
                                  "wait for it to end, or write elsewhere with --out") from None
        try:  # the file may have been removed by its last holder between our open and our lock: retry
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.write(fd, record)
        return fd
    raise OutputBusyError(f"{label}{target}: its lock {lock} keeps changing hands; try again")


def _release(lock: Path, fd: int) -> None:
    try:
        if os.path.samestat(os.fstat(fd), os.stat(lock)):
            lock.unlink()  # while still holding it: a process that opened it meanwhile sees it gone, retries
    except OSError:
        pass
    finally:
        os.close(fd)


def _make_partial(path: Path) -> tuple[Path, Path]:
    """A new temporary directory ``.NAME.RANDOM.partial`` beside ``path``, and its owner file
    ``.NAME.RANDOM.owner``, written first (so that there is never a partial directory without its owner)."""
    for _ in range(100):
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=OWNER_SUFFIX, dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(owner_record(path), f)
            f.write("\n")
        owner = Path(name)
        tmp = Path(name[:-len(OWNER_SUFFIX)] + PARTIAL_SUFFIX)
        try:
            tmp.mkdir(mode=0o700)
        except FileExistsError:
            owner.unlink()
            continue
        return tmp, owner
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(path.parent / f".{path.name}.*.partial"))


def _freed_bytes(root: Path) -> int:
    """The disk space that removing ``root`` frees: the blocks of its files and directories, not counting
    files linked elsewhere too (carried-over files of a --force run are the user's, still there)."""
    total = 0
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            try:
                st = os.lstat(os.path.join(dirpath, name))
            except OSError:
                continue
            if os.path.isdir(os.path.join(dirpath, name)) or st.st_nlink == 1:
                total += getattr(st, "st_blocks", 0) * 512 or st.st_size
    return total


def _names(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def _megabytes(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 100_000 else f"{n / 1e3:.0f} kB"


@dataclass
class Cleanup:
    """What :func:`clean_stale` found in a directory."""

    directory: Path
    removed: list[str] = field(default_factory=list)
    """Temporary directories of dead processes, removed (names)."""
    freed: int = 0
    """Bytes freed by removing them."""
    restored: list[str] = field(default_factory=list)
    """Targets put back from where an interrupted --force swap had moved them (names)."""
    unknown: list[str] = field(default_factory=list)
    """Temporary directories left alone: no owner file (an older vsform), or an owner on another host."""

    def text(self) -> str | None:
        """The note for the console (None when there is nothing to say)."""
        parts = []
        where = f"{self.directory}/"
        if self.removed:
            shown = _names(self.removed)
            parts.append(f"removed {len(self.removed)} temporary folder(s) of killed vsform runs in {where} "
                         f"({shown}): {_megabytes(self.freed)} freed")
        if self.restored:
            parts.append(f"put back {', '.join(self.restored)} in {where}, which a --force run killed while "
                         "replacing it had moved aside")
        if self.unknown:
            shown = _names(self.unknown)
            parts.append(f"left {len(self.unknown)} temporary folder(s) in {where} whose writer this host cannot "
                         f"check ({shown}): remove them if no vsform is writing there")
        return "; ".join(parts) or None


def clean_stale(directory: Path, holding: Path | None = None) -> Cleanup:
    """Remove the temporary directories that processes now dead left in ``directory``.

    A ``.NAME.RANDOM.partial`` (a run's unfinished output) or ``.NAME.RANDOM.old`` (a target moved aside
    by a --force swap) is removed when its owner file ``.NAME.RANDOM.owner`` names a process of this host
    that no longer runs (pid gone, a zombie, a later process with the same pid, or a reboot since); where
    the target NAME is missing and its ``.old`` is there (a kill between the two renames of a swap without
    RENAME_EXCHANGE), the old target is put back first, under NAME's lock. One whose owner is alive is
    never touched; one without an owner file, or whose owner is on another host, is left and listed. Lock
    files of dead holders are removed too. ``holding``: the target whose lock the caller holds.
    """
    found = Cleanup(Path(directory))
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return found
    names = {e.name for e in entries}
    owned: set[str] = set()
    for entry in entries:
        if not (entry.name.startswith(".") and entry.name.endswith(OWNER_SUFFIX)):
            continue
        stem = entry.name[:-len(OWNER_SUFFIX)]
        owned.update({stem + PARTIAL_SUFFIX, stem + ASIDE_SUFFIX})
        owner = _read_owner(Path(entry.path))
        partial, aside = Path(directory) / (stem + PARTIAL_SUFFIX), Path(directory) / (stem + ASIDE_SUFFIX)
        if owner is None:
            try:
                old_enough = time.time() - entry.stat().st_mtime > UNREADABLE_OWNER_AGE_S
            except OSError:
                continue
            if old_enough and not partial.exists() and not aside.exists():
                Path(entry.path).unlink(missing_ok=True)  # killed while writing it, before its directory
            continue
        alive = owner_alive(owner)
        if alive is not False:
            if alive is None:
                found.unknown += [p.name for p in (partial, aside) if p.exists()]
            continue
        target = Path(directory) / str(owner.get("target", ""))
        if aside.is_dir() and owner.get("target") and not os.path.lexists(target):
            if not _put_back(aside, target, holding):
                continue  # its target is being written now: left for a later run
            found.restored.append(target.name)
        for d in (partial, aside):
            if d.is_dir() and not d.is_symlink():
                found.freed += _freed_bytes(d)
                shutil.rmtree(d, ignore_errors=True)
                if not d.exists():
                    found.removed.append(d.name)
        if not partial.exists() and not aside.exists():
            Path(entry.path).unlink(missing_ok=True)  # last: while a directory is left, its owner is known
    for name in sorted(names - owned):
        if name.startswith(".") and (name.endswith(PARTIAL_SUFFIX) or name.endswith(ASIDE_SUFFIX)) \
                and re.fullmatch(r"\..+\.[^.]+\.(partial|old)", name) and (Path(directory) / name).is_dir():
            found.unknown.append(name)
        elif name.startswith(".") and name.endswith(LOCK_SUFFIX) and fcntl is not None:
            target = Path(directory) / name[1:-len(LOCK_SUFFIX)]
            with contextlib.suppress(OutputBusyError, OSError), output_lock(target):
                pass  # taken: its holder is dead; released: the file is removed
    return found


def _put_back(aside: Path, target: Path, holding: Path | None) -> bool:
    """Rename ``aside`` to the missing ``target``, under the target's lock (or the caller's)."""
    if holding is not None and Path(holding) == target:
        lock: contextlib.AbstractContextManager[None] = contextlib.nullcontext()
    else:
        lock = output_lock(target)
    try:
        with lock:
            if os.path.lexists(target):
                return False
            os.rename(aside, target)
            return True
    except (OutputBusyError, OSError):
        return False


# ---------------------------------------------------------------------------------------------------
# The swap of an old target for its new version
# ---------------------------------------------------------------------------------------------------

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_RENAMEAT2: list[Any] = []


def _renameat2() -> Any:
    """glibc's renameat2 (Linux 3.15, glibc 2.28), or None."""
    if not _RENAMEAT2:
        fn = None
        if sys.platform.startswith("linux"):
            try:
                fn = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
            except OSError:
                fn = None
            if fn is not None:
                fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
                fn.restype = ctypes.c_int
        _RENAMEAT2.append(fn)
    return _RENAMEAT2[0]


def exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (``renameat2(RENAME_EXCHANGE)``); False where the system or the
    file system cannot (then nothing was done)."""
    fn = _renameat2()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def swap_in(new: Path, path: Path, aside: Path) -> None:
    """Put the directory ``new`` at ``path`` where a directory already is, the old one never absent.

    With RENAME_EXCHANGE the two are exchanged in one step (``new`` then holds the old one, for the caller
    to remove). Without it, the old one is renamed to ``aside``, ``new`` renamed in (``aside`` left for the
    caller to remove); if that second rename fails, the old one is renamed back. A kill between the two
    renames leaves ``path`` missing and the old one at ``aside``: :func:`clean_stale` puts it back.
    """
    if exchange(new, path):
        return
    os.replace(path, aside)
    try:
        os.replace(new, path)
    except BaseException:
        os.replace(aside, path)
        raise


@dataclass
class Replacement:
    """What :func:`atomic_directory` did to an existing directory (filled in when the block succeeds)."""

    kept: list[str] = field(default_factory=list)
    """Files that were there, not written by this command, carried over (relative paths)."""


@contextlib.contextmanager
def atomic_directory(path: Path, force: bool = False, owns: Iterable[str] = (),
                     replacement: Replacement | None = None,
                     notify: Callable[[str], None] | None = None) -> Iterator[Path]:
    """A temporary directory beside ``path``, renamed onto it when the block succeeds.

    First the target's lock is taken (:func:`output_lock`: a second writer is refused here, at its start)
    and the temporary directories that dead processes left beside it are removed (:func:`clean_stale`;
    ``notify`` gets the note saying what was freed). An existing non-empty ``path`` is refused unless
    ``force``. With ``force`` the new directory replaces it, after the new one is complete and flushed to
    the disk, in one step where the system can (:func:`swap_in`): the old one is never absent. The files of
    the old one that this command did not write now -- and that do not match ``owns`` (glob patterns,
    relative paths, of files the command writes only sometimes, such as ``report.html``) -- are carried over
    into the new one first, so that a re-run never deletes a file it did not write (their relative paths end
    in ``replacement.kept``). On any error or interruption the temporary directory is removed: nothing
    half-written is left, and an existing ``path`` is untouched.
    """
    path = Path(path)
    patterns = tuple(owns)
    if path.exists() and not path.is_dir():
        check_target(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    with output_lock(path):
        cleanup = clean_stale(path.parent, holding=path)
        if notify is not None and cleanup.text():
            notify(cleanup.text())  # type: ignore[arg-type]
        check_target(path, force)
        tmp, owner = _make_partial(path)
        aside = tmp.with_name(tmp.name[:-len(PARTIAL_SUFFIX)] + ASIDE_SUFFIX)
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
            fsync_tree(tmp)  # complete on the disk before it takes the target's name
            with deferred_interrupt():
                check_target(path, force)
                if path.is_dir():
                    swap_in(tmp, path, aside)  # tmp (or aside) now holds the old one
                else:
                    os.replace(tmp, path)
                fsync_directory(path.parent)
            if replacement is not None:
                replacement.kept = kept
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
            if aside.exists() and os.path.lexists(path):  # else it is the old target: kept, to be put back
                shutil.rmtree(aside, ignore_errors=True)
            if not tmp.exists() and not aside.exists():
                owner.unlink(missing_ok=True)  # last: while a directory is left, its owner is known


@contextlib.contextmanager
def staged_files(directory: Path, force: bool, notify: Callable[[str], None] | None = None) -> Iterator[Path]:
    """A temporary directory beside ``directory`` whose files, when the block succeeds, are moved into
    ``directory`` (created if need be) -- refused, before any is moved, if one of them exists there and not
    ``force``. Other files in ``directory`` are left alone; nothing half-written is left on an error. The
    lock and the clean-up are those of :func:`atomic_directory`."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ScenarioError(f"{directory}: exists and is not a directory")
    directory.parent.mkdir(parents=True, exist_ok=True)
    with output_lock(directory, label=""):
        cleanup = clean_stale(directory.parent, holding=directory)
        if notify is not None and cleanup.text():
            notify(cleanup.text())  # type: ignore[arg-type]
        tmp, owner = _make_partial(directory)
        try:
            yield tmp
            open_permissions(tmp)
            files, _ = _tree(tmp)
            refuse_existing([directory / rel for rel in sorted(files)], force)
            directory.mkdir(parents=True, exist_ok=True)
            fsync_tree(tmp)
            with deferred_interrupt():
                for rel in sorted(files):
                    (directory / rel).parent.mkdir(parents=True, exist_ok=True)
                    os.replace(tmp / rel, directory / rel)
                for d in sorted({(directory / rel).parent for rel in files}):
                    fsync_directory(d)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
            if not tmp.exists():
                owner.unlink(missing_ok=True)
