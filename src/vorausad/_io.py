"""Safe file writing: atomic writes, writability checks, stray temp files, and folder locks.

* ``atomic_path`` / ``atomic_write_text``: a reader (or an interrupted run) never sees a
  half-written file. While it is written, a temporary file ``.NAME.<random>.tmp`` lives next to
  ``NAME`` and its writer holds an ``flock`` on it.
* ``remove_stale_temps``: temporary files of an interrupted write (a killed process) are removed
  by the next write to the same path. A temp file is stale exactly when nobody holds its lock
  (the kernel drops an ``flock`` when its process dies, even after ``kill -9``), so the temp
  file of a writer that is still running is never touched.
* ``check_writable``: an output path is probed (a real file is created and removed in the
  nearest existing folder) before a long computation, so that a read-only folder or a path
  under a file is reported at once, not after hours of training.
* ``FolderLock``: one process at a time per results folder (``flock``; fails at once).
* ``describe_os_error``: the one-line ``error:`` text of an ``OSError`` (what, which path).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from vorausad.errors import ConfigError, DataError

#: Name suffixes of the temporary files written by ``atomic_path`` and the simulator's writer.
TEMP_SUFFIXES = (".tmp", ".tmp.png")


def describe_os_error(exc: OSError) -> str:
    """``OSError`` -> one line naming the problem and the path(s), e.g. ``cannot write x: Permission denied``."""
    what = exc.strerror or (errno.errorcode.get(exc.errno or -1) if exc.errno else None) or str(exc) or type(exc).__name__
    paths = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    hint = ""
    if exc.errno == errno.ENOSPC:
        hint = " (free some space or choose another output folder)"
    elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        hint = " (check the folder's permissions or choose another output folder)"
    if paths:
        return f"{' -> '.join(paths)}: {what}{hint}"
    return f"{what}{hint}"


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        raise
    return True


def _is_stale(path: Path) -> bool:
    """True when nobody holds the writer's lock on ``path`` (file or folder)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        return _try_lock(fd)
    finally:
        os.close(fd)  # also releases the probe lock


def locked_temp(folder: str | os.PathLike[str], prefix: str, suffix: str = "", *, directory: bool = False) -> tuple[int, Path]:
    """A new temp file (or folder) in ``folder`` and an open descriptor holding its ``flock``.

    Another process's ``remove_stale_temps`` may find the new entry between its creation and
    the lock; the entry is then recreated (the lock is taken on the inode that is still there,
    checked by inode number), so a temp file in use is never one that a cleanup removed.
    """
    for _ in range(10):
        if directory:
            name = tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=folder)
            fd = os.open(name, os.O_RDONLY)
        else:
            fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=folder)
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            if os.stat(name).st_ino == os.fstat(fd).st_ino:
                return fd, Path(name)
        except FileNotFoundError:
            pass
        os.close(fd)
    raise OSError(errno.EAGAIN, "temporary files keep disappearing", str(folder))


def remove_stale_temps(path: str | os.PathLike[str], *, folders: bool = False) -> list[Path]:
    """Remove the temp files of interrupted writes of ``path``; returns what was removed.

    Temp files are ``.NAME.<random>.tmp`` (and ``.tmp.png``) next to ``path``; with
    ``folders`` also the temp folders of ``Detector.save`` (``.NAME.<random>`` and
    ``.NAME.old``). Only entries whose writer's lock is free are removed: a write still in
    progress in another process keeps its file.
    """
    out = Path(path)
    parent = out.parent
    prefix = f".{out.name}."
    removed: list[Path] = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        name = entry.name
        if not name.startswith(prefix):
            continue
        rest = name[len(prefix):]
        try:
            is_dir = entry.is_dir() and not entry.is_symlink()
            if not is_dir and entry.is_file() and not entry.is_symlink() and name.endswith(TEMP_SUFFIXES):
                if _is_stale(entry):
                    entry.unlink(missing_ok=True)
                    removed.append(entry)
            elif is_dir and folders and (rest == "old" or re.fullmatch(r"[A-Za-z0-9_]{8}", rest)):
                if _is_stale(entry):
                    shutil.rmtree(entry, ignore_errors=True)
                    removed.append(entry)
        except OSError:
            continue
    return removed


def _nearest_existing(path: Path) -> Path:
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    return probe


def check_writable(path: str | os.PathLike[str], *, kind: str = "file") -> Path:
    """``path`` as a Path if a ``kind`` ("file" or "folder") can be written there, else ``DataError``.

    The nearest existing folder on the way to ``path`` must be a folder in which a file can
    really be created (probed with a temporary file: ``os.access`` is wrong for root, ACLs and
    read-only mounts) and that has space left; an existing ``path`` must be of the right kind.
    Nothing is left behind.
    """
    target = Path(path)
    if kind == "file" and target.is_dir():
        raise DataError(f"cannot write {target}: it is a folder")
    if kind == "folder" and target.exists() and not target.is_dir():
        raise DataError(f"cannot write into {target}: it exists and is not a folder")
    base = _nearest_existing(target if kind == "folder" else target.parent)
    if not base.is_dir():
        raise DataError(f"cannot write {target}: {base} is not a folder")
    try:
        fd, name = tempfile.mkstemp(prefix=".vorausad-write-test.", suffix=".tmp", dir=base)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise DataError(f"cannot write {target}: {describe_os_error(exc)}") from None
    if _disk_full(base):
        raise DataError(f"cannot write {target}: no space left on the file system of {base} (free some space or choose another output folder)")
    return target


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path`` in one rename.

    The parent folder is created. On an exception the temporary file is removed and ``path``
    is left as it was. ``suffix`` ends the temporary name (e.g. ".tmp.png" for writers that
    pick the format from the file name). The result gets the usual mode (umask), not mkstemp's
    0600. Stray temp files of earlier, interrupted writes of ``path`` are removed first; this
    write's own temp file is locked while it exists so that no other process removes it. A
    writer that fails with its own exception type while the file system is full (``torch.save``
    raises ``RuntimeError``) is reported as the ``OSError`` it is (ENOSPC, naming ``path``).
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(out)
    fd, tmp = locked_temp(out.parent, f".{out.name}.", suffix)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except Exception as exc:
        full = not isinstance(exc, OSError) and _disk_full(out.parent)
        tmp.unlink(missing_ok=True)
        if full:  # a writer that reports a full disk as its own error type (torch.save: RuntimeError)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(out)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)


#: Less free space than this on the file system of a failed write counts as a full disk.
FULL_DISK_BYTES = 64 * 1024


def _disk_full(folder: Path) -> bool:
    """True when the file system of ``folder`` has (almost) no space left for this process."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < FULL_DISK_BYTES


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8); returns ``path`` as a Path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


class FolderLock:
    """An exclusive, non-blocking lock on a folder (``FOLDER/.vorausad.lock``) for one process.

    ``acquire`` fails at once with ``ConfigError`` naming the holder's pid and start time when
    another process holds it. The lock is an ``flock``: the kernel releases it when the
    holder exits, however it ends, so a killed run never leaves the folder locked. The file
    is removed on ``release``. ``name`` picks another lock file in the folder (``output_lock``:
    one per output file).
    """

    NAME = ".vorausad.lock"

    def __init__(self, folder: str | os.PathLike[str], *, what: str = "vorausad run", name: str = NAME) -> None:
        self.folder = Path(folder)
        self.path = self.folder / name
        self.what = what
        self.target = self.folder if name == self.NAME else self.folder / name.removeprefix(".").removesuffix(".lock")
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        self.folder.mkdir(parents=True, exist_ok=True)
        for _ in range(5):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
            if not _try_lock(fd):
                try:
                    holder = os.read(fd, 200).decode("utf-8", "replace").strip() or "unknown"
                finally:
                    os.close(fd)
                raise ConfigError(
                    f"{self.target} is in use by another {self.what} ({holder}); wait for it to finish or choose another --out"
                )
            try:  # the holder before us may have removed the file between our open and our lock
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"pid {os.getpid()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}".encode())
            self._fd = fd
            return self
        raise ConfigError(f"could not lock {self.folder}: the lock file keeps changing")

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def output_lock(path: str | os.PathLike[str], *, what: str) -> FolderLock:
    """The lock of one output file ``path`` (``.NAME.lock`` beside it), acquired; release it when done.

    Held by a writer that does not lock its own temp file (the simulator's streaming writer):
    while no process holds it, no such write of ``path`` is in progress, so the stray temp files
    of one that was killed can be removed (``remove_stale_temps``).
    """
    out = Path(path)
    return FolderLock(out.parent, what=what, name=f".{out.name}.lock").acquire()


def save_figure(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write a matplotlib figure to ``path`` atomically (a temp file renamed into place) and
    close it, also when writing fails; returns the path."""
    import matplotlib.pyplot as plt

    out = Path(path)
    try:
        with atomic_path(out, suffix=".tmp.png") as tmp:
            fig.savefig(tmp)
    finally:
        plt.close(fig)
    return out
