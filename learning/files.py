"""Atomic file writing: a file appears complete under its name or not at all.

Every writer in this package goes through :func:`atomic_write`: the content is
written to a temporary file in the destination folder, flushed, and moved into
place with ``os.replace`` (atomic on POSIX and Windows when source and target are
on the same file system).  An existing file is refused unless ``overwrite`` is set.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def check_writable(path: str | os.PathLike[str], overwrite: bool) -> Path:
    """Refuse to replace an existing file unless ``overwrite``; return the path.

    Raises
    ------
    FileExistsError
        If ``path`` exists and ``overwrite`` is false.
    FileNotFoundError
        If the parent folder does not exist.
    """
    p = Path(path)
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass --overwrite (overwrite=True) to replace it")
    if not p.parent.is_dir():
        raise FileNotFoundError(f"folder {p.parent} does not exist (needed for {p.name})")
    return p


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], overwrite: bool = False, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success move it onto ``path``.

    Parameters
    ----------
    path : path-like
        Destination file.
    overwrite : bool
        Replace an existing file.
    mode : str
        ``"wb"`` or ``"w"`` (text, UTF-8, ``\\n`` line ends).

    Yields
    ------
    file : file object
        Write the content here.  If the block raises, the temporary file is
        removed and ``path`` is untouched.
    """
    p = check_writable(path, overwrite)
    fd, tmp = _mkstemp_beside(p)
    try:
        f: IO = os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, encoding="utf-8", newline="\n")
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _mkstemp_beside(p: Path) -> tuple[int, str]:
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    # mkstemp creates 0600; give the file the permissions a plain open() would
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return fd, tmp


def reserve_temporary(path: str | os.PathLike[str]) -> str:
    """Create an empty temporary file beside ``path`` (for writers that need a file name); return its name.

    The caller moves it onto ``path`` with ``os.replace`` or removes it.
    """
    fd, tmp = _mkstemp_beside(Path(path))
    os.close(fd)
    return tmp
