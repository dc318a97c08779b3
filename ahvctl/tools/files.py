"""Files written whole or not at all."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["write_atomic", "atomic_file", "naming"]


def write_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same
    directory, renamed over ``path`` when complete; the temporary is removed
    on any failure (a full disk, an interrupt), so a reader sees the old
    file or the new one, never a part."""
    with atomic_file(path) as fh:
        fh.write(text)


@contextlib.contextmanager
def atomic_file(path, newline: str | None = None):
    """A text file to write ``path`` with, piece by piece: a temporary in
    the same directory, renamed over ``path`` when the block ends, removed
    if it raises (as :func:`write_atomic`; an OSError names ``path``).
    ``newline`` as :func:`open` takes it (``""`` for csv)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        # the mode of the file replaced, else the umask's (not mkstemp's
        # private 0600)
        try:
            mode = path.stat().st_mode & 0o777
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.fchmod(fd, mode)
        with os.fdopen(fd, "w", newline=newline) as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise naming(exc, path) from None
        raise


def naming(exc: OSError, path) -> OSError:
    """``exc`` with ``path`` as its file name if it names none (an
    ``OSError`` from a write or a flush, e.g. a full disk: ``[Errno 28] No
    space left on device: '<path>'``)."""
    if exc.filename is not None or exc.errno is None:
        return exc
    return type(exc)(exc.errno, exc.strerror, str(path))


def _umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
