"""Atomic writes: complete files or none, no overwrite without the flag, plain permissions."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from learning.files import atomic_write, check_writable, reserve_temporary


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_write(target, overwrite=True, mode="w") as f:
            f.write("half of the new")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_write_replaces_only_with_overwrite(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    with atomic_write(target) as f:
        f.write(b"one")
    with pytest.raises(FileExistsError, match="out.bin exists; pass --overwrite"):
        with atomic_write(target) as f:
            f.write(b"two")
    assert target.read_bytes() == b"one"
    with atomic_write(target, overwrite=True) as f:
        f.write(b"two")
    assert target.read_bytes() == b"two"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_missing_folder_and_reserved_names(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        check_writable(tmp_path / "no" / "file.csv", overwrite=False)
    name = Path(reserve_temporary(tmp_path / "x.rrd"))
    assert name.parent == tmp_path and name.name.startswith(".x.rrd.") and name.exists()
