"""Atomic writes: complete files or none, no overwrite without the flag, plain permissions, one temp-name pattern."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from common.errors import InputError
from common.files import (
    TMP_PREFIX,
    OutputExistsError,
    atomic_path,
    atomic_write,
    check_writable,
    read_json_input,
    remove_stale_temporaries,
    replace_dir,
    temporary_beside,
    temporary_dir_beside,
    write_json_atomic,
    write_text_atomic,
)


def plain_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_write(target, mode="w") as f:
            f.write("half of the new")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_write_replaces_only_with_overwrite_and_gets_plain_permissions(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "out.bin"  # the folder is created
    with atomic_write(target, overwrite=False) as f:
        f.write(b"one")
    with pytest.raises(OutputExistsError, match="out.bin already exists; pass --overwrite"):
        with atomic_write(target, overwrite=False) as f:
            f.write(b"two")
    assert target.read_bytes() == b"one"
    with atomic_write(target) as f:
        f.write(b"two")
    assert target.read_bytes() == b"two"
    assert target.stat().st_mode & 0o777 == plain_mode()  # not mkstemp's 0600
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.bin"]


def test_text_and_json_helpers(tmp_path: Path) -> None:
    assert write_text_atomic(tmp_path / "a.txt", "é\n").read_bytes() == "é\n".encode()
    assert (
        write_json_atomic(tmp_path / "a.json", {"x": [1, 2]}, indent=2).read_text()
        == '{\n  "x": [\n    1,\n    2\n  ]\n}\n'
    )
    assert write_json_atomic(tmp_path / "b.json", {"x": 1}).read_text() == '{"x": 1}'


def test_check_writable_refuses_a_file_as_a_folder(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("")
    with pytest.raises(NotADirectoryError, match="is a file, not a folder"):
        check_writable(tmp_path / "f" / "deeper" / "x.json", overwrite=True, what="--out")
    with pytest.raises(OutputExistsError, match="^--out .* already exists"):
        check_writable(tmp_path / "f", overwrite=False, what="--out")
    assert check_writable(tmp_path / "new" / "x.json", overwrite=False) == tmp_path / "new" / "x.json"


def test_atomic_path_moves_what_the_writer_wrote_or_nothing(tmp_path: Path) -> None:
    target = tmp_path / "r.rrd"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(f"{TMP_PREFIX}r.rrd.") and tmp.suffix == ".rrd"
        tmp.write_bytes(b"data")
    assert target.read_bytes() == b"data"
    with pytest.raises(ValueError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise ValueError("writer failed")
    assert target.read_bytes() == b"data" and sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]


def test_replace_dir_and_stale_temporaries(tmp_path: Path) -> None:
    out = tmp_path / "out"
    new = temporary_dir_beside(out)
    (new / "a").write_text("1")
    replace_dir(new, out, overwrite=False)
    assert (out / "a").read_text() == "1"
    again = temporary_dir_beside(out)
    (again / "b").write_text("2")
    with pytest.raises(OutputExistsError):
        replace_dir(again, out, overwrite=False)
    replace_dir(again, out, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["b"]
    # leftovers of killed writers: a file, a folder with files in it, one deeper down
    temporary_beside(tmp_path / "x.json", ".json")
    (temporary_dir_beside(tmp_path / "d") / "inner.png").write_bytes(b"")
    temporary_beside(out / "y.png")
    assert remove_stale_temporaries(tmp_path) == 3
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == ["out", "out/b"]


def test_read_json_input_names_what_is_wrong_in_one_line(tmp_path: Path) -> None:
    good, bad = tmp_path / "m.json", tmp_path / "b.json"
    good.write_text('{"a": [1, 2]}')
    bad.write_text("{not json")
    assert read_json_input(good, "input mapping") == {"a": [1, 2]}
    with pytest.raises(InputError, match=rf"^input mapping {tmp_path / 'none.json'}: no such file$"):
        read_json_input(tmp_path / "none.json", "input mapping")

    class ScriptError(InputError):
        pass

    with pytest.raises(ScriptError, match=rf"^script {bad}: not valid JSON \(Expecting"):
        read_json_input(bad, "script", ScriptError)
