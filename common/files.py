"""Atomic file writing: a reader never sees a half-written file, and nothing is replaced without being asked.

Every writer in the toolkit goes through :func:`atomic_write` (or the helpers
on top of it): the content goes to a temporary file in the destination folder,
is flushed and fsynced, and is moved onto its name with ``os.replace`` (atomic
on POSIX when source and target are on one file system).  If the writer
raises, the temporary file is removed and the destination is untouched.

Temporary names are ``.tmp-<name>.<random><suffix>`` beside their target, one
pattern for files and folders, so that :func:`remove_stale_temporaries` finds
every leftover of an interrupted run.  Temporary files get the permissions a
plain ``open()`` would give (``0o666 & ~umask``), not ``mkstemp``'s 0600.

The one reader here, :func:`read_json_input`, is for JSON files a user names
(scripts, mappings): missing or malformed, they are one-line bad input.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from common.errors import InputError

TMP_PREFIX = ".tmp-"
"""Every temporary file or folder of an atomic write starts with this."""


class OutputExistsError(FileExistsError):
    """The output exists and the caller did not say to replace it (bad input: the CLIs exit with status 2)."""


def umask() -> int:
    """The process's file-creation mask."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: str | os.PathLike[str], overwrite: bool, what: str = "output", file: bool = False) -> Path:
    """Refuse what cannot or must not be written at ``path``; return the path.

    Call it before any work, so that a refused run costs nothing.  A missing parent folder is
    fine (the writers create it), but the nearest existing one must be a writable folder.

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``overwrite`` is false.
    IsADirectoryError
        ``file`` is true and ``path`` is a folder.
    NotADirectoryError
        A parent of ``path`` is a file.
    PermissionError
        The nearest existing parent is not writable.
    """
    p = Path(path)
    if p.exists() and not overwrite:
        raise OutputExistsError(f"{what} {p} already exists; pass --overwrite to replace it")
    if file and p.is_dir():
        raise IsADirectoryError(f"{what} {p} is a folder, expected a file path")
    parent = next((q for q in p.parents if q.exists()), Path("."))
    if not parent.is_dir():
        raise NotADirectoryError(f"{what} {p}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK):
        raise PermissionError(f"{what} {p}: cannot write in {parent}")
    return p


def temporary_beside(path: str | os.PathLike[str], suffix: str = "") -> Path:
    """Create an empty temporary file beside ``path`` (its folder is created); the caller replaces or removes it."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f"{TMP_PREFIX}{p.name}.", suffix=suffix, dir=p.parent)
    os.fchmod(fd, 0o666 & ~umask())
    os.close(fd)
    return Path(name)


def temporary_dir_beside(path: str | os.PathLike[str]) -> Path:
    """Create an empty temporary folder beside ``path``, to be moved onto it by :func:`replace_dir`."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{p.name}.", dir=p.parent))
    tmp.chmod(0o777 & ~umask())
    return tmp


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], overwrite: bool = True, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` for writing; when the block ends without error, move it onto ``path``.

    Parameters
    ----------
    path : path-like
        Destination file; its folder is created.
    overwrite : bool
        Replace an existing file (False: :class:`OutputExistsError` before anything is written).
    mode : str
        ``"wb"`` or ``"w"`` (text: UTF-8, ``\\n`` line ends).
    """
    p = check_writable(path, overwrite)
    tmp = temporary_beside(p, p.suffix)
    try:
        with open(tmp, mode) if "b" in mode else open(tmp, mode, encoding="utf-8", newline="\n") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], overwrite: bool = True) -> Iterator[Path]:
    """A temporary file name beside ``path`` for writers that want a name (``torch.save``, ``cv2.imwrite``, rerun).

    The file the block wrote there is fsynced and moved onto ``path``; on error it is removed.
    """
    p = check_writable(path, overwrite)
    tmp = temporary_beside(p, p.suffix)
    try:
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes, overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_write(path, overwrite) as f:
        f.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike[str], text: str, overwrite: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_write(path, overwrite, mode="w") as f:
        f.write(text)
    return Path(path)


def read_json_input(path: str | os.PathLike[str], what: str, error: type[InputError] = InputError) -> Any:
    """The parsed JSON of ``path``; ``error`` (``WHAT PATH: no such file`` / ``... not valid JSON (why)``) otherwise."""
    p = Path(path)
    if not p.is_file():
        raise error(f"{what} {p}: no such file")
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise error(f"{what} {p}: not valid JSON ({err})") from None


def write_json_atomic(
    path: str | os.PathLike[str], data: Any, indent: int | None = None, overwrite: bool = True
) -> Path:
    """Write ``data`` as JSON to ``path`` atomically (a trailing newline when indented); returns the path."""
    text = json.dumps(data, indent=indent) + ("\n" if indent is not None else "")
    return write_text_atomic(path, text, overwrite)


def replace_dir(src: Path, dst: Path, overwrite: bool) -> None:
    """Move a finished folder ``src`` onto ``dst``; an existing ``dst`` is replaced only with ``overwrite``.

    The old folder is renamed aside first and deleted after the move, so ``dst`` is at every moment
    either the old folder or the new one.
    """
    if not dst.exists():
        os.replace(src, dst)
        return
    if not overwrite:
        raise OutputExistsError(f"output {dst} already exists; pass --overwrite to replace it")
    old = temporary_dir_beside(dst)
    os.replace(dst, old / dst.name)
    os.replace(src, dst)
    shutil.rmtree(old, ignore_errors=True)


def remove_stale_temporaries(root: str | os.PathLike[str]) -> int:
    """Delete the leftovers of interrupted atomic writes under ``root`` (files and folders); returns how many."""
    stale = sorted(Path(root).rglob(TMP_PREFIX + "*"), key=lambda q: len(q.parts))
    n = 0
    for p in stale:
        if not p.exists() and not p.is_symlink():
            continue  # inside a stale folder removed before
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        n += 1
    return n
