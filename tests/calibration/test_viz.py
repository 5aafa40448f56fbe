"""Picture folders: built under a temporary name, moved into place whole."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from calibration.viz import write_picture_dir
from common.files import OutputExistsError


def _fill(text: str) -> Callable[[Path], None]:
    def fill(tmp: Path) -> None:
        (tmp / "a.txt").write_text(text)

    return fill


def _broken(tmp: Path) -> None:
    (tmp / "half.txt").write_text("half")
    raise RuntimeError("rendering failed")


def test_a_picture_folder_is_replaced_whole_or_not_at_all(tmp_path: Path) -> None:
    viz = tmp_path / "viz"
    write_picture_dir(viz, False, _fill("one"))
    assert [p.name for p in viz.iterdir()] == ["a.txt"] and (viz / "a.txt").read_text() == "one"
    with pytest.raises(OutputExistsError, match="already exists"):
        write_picture_dir(viz, False, _fill("two"))
    with pytest.raises(RuntimeError, match="rendering failed"):
        write_picture_dir(viz, True, _broken)
    assert [p.name for p in viz.iterdir()] == ["a.txt"] and (viz / "a.txt").read_text() == "one"
    write_picture_dir(viz, True, _fill("three"))
    assert (viz / "a.txt").read_text() == "three"
    assert [p.name for p in tmp_path.iterdir()] == ["viz"]  # no temporary folder left beside it
