"""One study per output directory at a time.

:func:`lock_directory` holds an advisory lock (``fcntl.flock``) on a lock
file in the directory for as long as a study writes there.  The kernel
releases it when the holder exits in any way (an exception, a signal,
``kill -9``), so a stale lock never blocks the next study; a second study
into the same directory is refused at once with a message naming the
holder's PID.  Worker processes forked by the holder close their copy of
the lock (:func:`close_inherited`), so it is released with the holder
itself, not with its last worker.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from ..errors import InputError

__all__ = ["DirectoryLocked", "lock_directory", "locks_output",
           "close_inherited", "LOCK_NAME"]

#: Name of the lock file in a locked directory (removed on release).
LOCK_NAME = ".ahvctl.lock"

# file descriptors of the locks this process holds (closed in a fork)
_HELD: set[int] = set()


class DirectoryLocked(InputError):
    """Another process holds the output directory (a ValueError); ``pid``
    is the holder's process id, when it could be read."""

    def __init__(self, message: str, pid: int | None = None):
        super().__init__(message)
        self.pid = pid

    def __reduce__(self):
        return type(self), (self.args[0], self.pid)


@contextlib.contextmanager
def lock_directory(path, what: str = "study"):
    """Hold ``path`` (a directory, created if missing) for one study.

    On leaving, the lock is released and its file removed; if the
    directory was created here and the block raised, the directory is
    removed again when nothing was written into it (a refused command
    leaves nothing behind).

    Raises
    ------
    DirectoryLocked
        Another process holds the directory: ``<path> is in use by another
        <what> (PID n); wait for it to end or use another --out``.
    """
    import fcntl

    path = Path(path)
    created = not path.exists()
    path.mkdir(parents=True, exist_ok=True)
    lock = path / LOCK_NAME
    try:
        fd = _acquire(lock, fcntl)
    except DirectoryLocked as exc:
        holder = "" if exc.pid is None else f" (PID {exc.pid})"
        raise DirectoryLocked(
            f"{path} is in use by another {what}{holder}; wait for it to "
            "end or use another --out", exc.pid) from None
    except BaseException:
        if created:
            _remove_empty(path)
        raise
    _HELD.add(fd)
    try:
        yield path
    except BaseException:
        _release(lock, fd, fcntl)
        if created:
            _remove_empty(path)
        raise
    _release(lock, fd, fcntl)


def locks_output(what: str):
    """Decorate a study whose first argument is its output directory: the
    study runs holding the directory (:func:`lock_directory`; no lock for
    an output directory of None)."""
    import functools

    def decorate(study):
        @functools.wraps(study)
        def locked(out_dir=None, *args, **kwargs):
            if out_dir is None:
                return study(out_dir, *args, **kwargs)
            with lock_directory(out_dir, what):
                return study(out_dir, *args, **kwargs)
        return locked
    return decorate


def _acquire(lock: Path, fcntl) -> int:
    """The descriptor of ``lock``, exclusively locked and holding our PID.
    A lock file removed by its previous holder between our open and our
    lock is opened again (a lock on a removed file locks nothing)."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _read_pid(fd)
            os.close(fd)
            raise DirectoryLocked("locked", pid) from None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return fd


def _read_pid(fd: int) -> int | None:
    try:
        return int(os.pread(fd, 32, 0).decode().strip())
    except (OSError, ValueError):
        return None


def _release(lock: Path, fd: int, fcntl) -> None:
    _HELD.discard(fd)
    with contextlib.suppress(OSError):
        lock.unlink()           # while still locked: no one else holds it
    with contextlib.suppress(OSError):
        fcntl.flock(fd, fcntl.LOCK_UN)
    with contextlib.suppress(OSError):
        os.close(fd)


def _remove_empty(path: Path) -> None:
    """Remove ``path`` if it holds nothing but empty directories."""
    with contextlib.suppress(OSError):
        for sub in sorted(path.rglob("*"), reverse=True):
            if sub.is_dir():
                sub.rmdir()
        path.rmdir()


def close_inherited() -> None:
    """In a forked child: close the copies of the parent's locks (the
    lock stays the parent's; it ends with the parent)."""
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()
